# Pitch-rate feedback to the flap hinge moment on the Conner airfoil (examples/pitch_feedback.py,
# found next to this file). Run it:
#   aeroservo-sim simulate --controller examples/pitch_feedback.yaml --json
#   aeroservo-sim run --controller examples/pitch_feedback.yaml --duration 5
type: class
description: flap hinge moment proportional to the pitch rate, channels looked up by name
class: pitch_feedback:PitchFeedback
options:
  gain: -0.05            # N m per rad/s
  rate: alpha_dot        # the rate sensor, where the model has one (kind: velocity)
  angle: alpha           # else the pitch angle, differenced over one step
  command: flap_moment   # the input commanded
