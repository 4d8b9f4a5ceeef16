# BAD INPUT: no structure
name: conner_freeplay
description: 'Conner et al. (1997) airfoil with +-2.12 deg flap freeplay; Theodorsen
  aerodynamics with a 4-lag Roger fit; three sub-linear systems switched on the flap
  angle.

  '
parameters: {K_beta: 3.9, delta0: radians(2.12)}
coordinates:
- {name: h, unit: m, description: 'plunge, positive down'}
- {name: alpha, unit: rad, description: 'pitch, positive nose up'}
- {name: beta, unit: rad, description: 'flap angle relative to the airfoil, trailing
    edge down'}
aerodynamics:
  type: theodorsen
  semichord: 0.127
  elastic_axis: -0.5
  hinge: 0.5
  dofs: {plunge: h, pitch: alpha, flap: beta}
  gust: true
  rfa:
    lag_roots: [0.05, 0.2, 0.6, 1.5]
    k_max: 3.0
    n_k: 61
flight:
  density: 1.225
  speeds: [6.453, 10.3, 17.447]
inputs:
- name: flap_moment
  unit: N m
  force: {beta: 1.0}
nonlinear_parameters:
- name: flap_angle
  unit: rad
  coefficients: {beta: 1.0}
  breakpoints: [-delta0, delta0]
regions:
- name: flap_below
  cell: [0]
  offset_force: {beta: -K_beta * delta0}
- name: freeplay
  cell: [1]
  K:
  - [2818.8, 0, 0]
  - [0, 37.3, 0]
  - [0, 0, 0]
- name: flap_above
  cell: [2]
  offset_force: {beta: K_beta * delta0}
nominal_region: flap_above
outputs:
- name: h
  unit: m
  kind: displacement
  coefficients: {h: 1}
- name: alpha
  unit: rad
  kind: displacement
  coefficients: {alpha: 1}
- name: beta
  unit: rad
  kind: displacement
  coefficients: {beta: 1}
- name: hinge_moment
  unit: N m
  kind: load
  coefficients: {beta: 1}
limits: {h: 0.2, alpha: 1.0, beta: 1.5}
