"""ROS 2 nodes of aeroservo_sim (plant, controller, disturbance, recorder) and their helpers."""
