# BAD INPUT: a stiffness matrix that is not symmetric
# Conner 3-DOF typical section with control-surface freeplay, per unit span.
# Structure: Chen & Sulaeman (2003), eq. 7-9 (from Conner, Tang, Dowell & Virgin, J. Fluids and
# Structures 11, 1997). Coordinates as in Theodorsen: h plunge positive down, alpha pitch nose
# up, beta flap relative to the airfoil, trailing edge down.
name: conner_freeplay
description: >
  Conner et al. (1997) airfoil with +-2.12 deg flap freeplay; Theodorsen aerodynamics with a
  4-lag Roger fit; three sub-linear systems switched on the flap angle.
parameters:
  K_beta: 3.9               # N m/rad, flap hinge stiffness outside the freeplay band
  delta0: radians(2.12)     # rad, half width of the freeplay band
coordinates:
  - {name: h, unit: m, description: "plunge, positive down"}
  - {name: alpha, unit: rad, description: "pitch, positive nose up"}
  - {name: beta, unit: rad, description: "flap angle relative to the airfoil, trailing edge down"}
structure:
  M: [[3.293, 0.0859, 0.0039],
      [0.0859, 0.0135, 0.0008],
      [0.0039, 0.0008, 0.000326]]
  B: [[3.29618, 0.03517, -0.0000356],
      [0.03517, 0.03042, 0.00202],
      [-0.0000356, 0.00202, 0.0007757]]
  K: [[2818.8, 0, 40],
      [0, 37.3, 0],
      [0, 0, K_beta]]
aerodynamics:
  type: theodorsen
  semichord: 0.127          # m
  elastic_axis: -0.5        # a, semichords from mid-chord (quarter chord)
  hinge: 0.5                # c, semichords from mid-chord (3/4 chord)
  dofs: {plunge: h, pitch: alpha, flap: beta}
  gust: true
  rfa:
    lag_roots: [0.05, 0.2, 0.6, 1.5]
    k_max: 3.0
    n_k: 61
flight:
  density: 1.225            # kg/m^3
  speed: 17.447            # m/s, the airspeed of a run unless one is given
  speeds: [6.453, 10.3, 17.447]
initial: {alpha: 0.01}    # rad: the initial condition of a run unless one is given
inputs:
  - {name: flap_moment, unit: N m, force: {beta: 1.0}}
nonlinear_parameters:
  - name: flap_angle
    unit: rad
    coefficients: {beta: 1.0}
    breakpoints: [-delta0, delta0]
regions:
  - name: flap_below         # beta < -delta0: hinge moment K_beta (beta + delta0)
    cell: [0]
    offset_force: {beta: -K_beta * delta0}
  - name: freeplay           # |beta| <= delta0: no hinge stiffness
    cell: [1]
    K: [[2818.8, 0, 0], [0, 37.3, 0], [0, 0, 0]]
  - name: flap_above         # beta > delta0: hinge moment K_beta (beta - delta0)
    cell: [2]
    offset_force: {beta: K_beta * delta0}
nominal_region: flap_above
outputs:
  - {name: h, unit: m, kind: displacement, coefficients: {h: 1}}
  - {name: alpha, unit: rad, kind: displacement, coefficients: {alpha: 1}}
  - {name: beta, unit: rad, kind: displacement, coefficients: {beta: 1}}
  - {name: hinge_moment, unit: N m, kind: load, coefficients: {beta: 1}}
limits: {h: 0.2, alpha: 1.0, beta: 1.5}
