# A nonlinearity overlay (docs: "A nonlinearity on an imported model"): the BAH wing imported
# from its Nastran SOL 145 deck (examples/nastran_bah/) on a root mount whose pitch spring is
# bilinear, stiff within +-alpha0 of root pitch and softer beyond (a softening attachment).
# First write the base:
#   aeroservo-sim import-nastran examples/nastran_bah/bah_plane_qhh.bdf -o examples/nastran_bah/model
base: ../nastran_bah/model/bah_plane_qhh.yaml
name: bah_root_pitch_bilinear
description: >
  BAH wing (Nastran SOL 145 import) on a root mount: a plunge spring k_plunge at grid 1 (T3)
  and a bilinear pitch spring at grid 1 (R2), k_stiff for |root pitch| < alpha0 and k_soft
  beyond, its moment continuous at +-alpha0; three sub-linear systems switched on the root
  pitch.
parameters:
  k_plunge: 1.0e8           # N/m, mount plunge spring at grid 1, T3 (every region)
  k_stiff: 1.0e9            # N m/rad, mount pitch spring within the band
  k_soft: 2.5e8             # N m/rad, beyond the band
  alpha0: radians(0.1)      # rad, half width of the stiff band
springs:                    # in every region
  - {name: mount_plunge, stiffness: k_plunge, displacements: [{grid: 1, component: T3}]}
nonlinear_parameters:
  - name: root_pitch
    unit: rad
    displacements: [{grid: 1, component: R2, coefficient: 1.0}]
    breakpoints: [-alpha0, alpha0]
regions:
  - name: pitch_soft_below  # root pitch < -alpha0: moment k_stiff (-alpha0) + k_soft (a + alpha0)
    cell: [0]
    springs: [{parameter: root_pitch, stiffness: k_soft, zero_force_at: -alpha0 * (1 - k_stiff / k_soft)}]
  - name: pitch_stiff       # |root pitch| <= alpha0: moment k_stiff a
    cell: [1]
    springs: [{parameter: root_pitch, stiffness: k_stiff}]
  - name: pitch_soft_above  # root pitch > alpha0: moment k_stiff alpha0 + k_soft (a - alpha0)
    cell: [2]
    springs: [{parameter: root_pitch, stiffness: k_soft, zero_force_at: alpha0 * (1 - k_stiff / k_soft)}]
nominal_region: pitch_stiff
flight: {speed: 20.0, speeds: [20.0]}   # m/s: below the imported model's lowest instability
initial: {mode2: 8.0}                   # rigid pitch mode: root pitch about 0.95 deg
outputs:
  - {name: root_pitch, unit: rad, kind: displacement,
     displacements: [{grid: 1, component: R2}]}
  - {name: tip_heave, unit: m, kind: displacement, displacements: [{grid: 6, component: T3}]}
