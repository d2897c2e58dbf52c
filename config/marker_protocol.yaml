# Marker-placement protocol of the human clusters: where the lab puts each brace on its segment,
# as a lab's marker-placement protocol document states it. Read by exo_core.kinematics.scaling (segment
# scaling from the static trial, like OpenSim's scale tool); NOT used by calibration, which
# finds each marker's actual place from the static trial (CONTRACT.md, Markers: "where each
# marker sits on a human segment is not given" by the recording -- so it comes from here).
#
# This file describes the simulated lab's protocol (exo_core/lab/marker_layout.py human_layout
# and config/lab.yaml sensors.markers.brace): each brace is centred `standoff_m` = 0.06 m off
# the segment's centre of mass -- lateral on the limbs, posterior on the pelvis, trunk and head,
# on the instep of the feet (0.06 m along (0, +-0.5, 1)/|.|) -- strapped within
# +-`placement_m` = 0.023 m per axis of that place (uniform), its three markers a triangle
# around the brace centre.
# Another lab replaces these numbers with its own protocol's.
#
# Per cluster (named as its segment, CONTRACT.md):
#   along:  the nominal brace centre's distance from the segment's proximal joint centre along
#           the segment's long axis, as a fraction of the segment length (segment frames and
#           long axes: exo_core/subject.py; pelvis from MIDH upward; foot from the ankle (LMAL)
#           toward the toes). Here the COM positions of de Leva (1996), J. Biomech. 29:1223,
#           Table 4, male column (config/anthropometry.yaml com_pct: pelvis 1 - 0.6115, trunk_mid
#           1 - 0.4502, trunk_upper 1 - 0.5066, head 1 - 0.5002, thigh 0.4095, shank 0.4459,
#           upper arm 0.5772; forearm = forearm + hand lumped; foot: heel-toe COM 0.4415 minus
#           the ankle's 0.23 of the foot length behind it). The female column differs by up to
#           0.05 of the length (thigh 0.3612): a protocol bias for female subjects.
#   offset: m, in the segment frame (x forward, y the subject's left, z up in the static trial),
#           added to the point on the axis. Foot z: 0.0537 instep standoff minus the foot COM's
#           0.020 below the ankle (half the ankle height of a 1.79 m male, anthropometry.yaml).
#
# centroid_tolerance_m: standard deviation, per axis, of a brace's centroid (mean of its three
# markers) about its nominal place. The lab's brace centres are uniform within +-0.023 m per
# axis: 0.023 / sqrt(3) = 0.0133 m (the triangle's own centroid is within a few mm of the brace
# centre). exo_core.kinematics.scaling propagates it into each scale factor's standard error.
protocol:
  name: simulated lab clusters (lab/marker_layout.py)
  centroid_tolerance_m: 0.0133
  clusters:
    pelvis:      {along: 0.3885, offset: [-0.06, 0.0, 0.0]}
    trunk_mid:   {along: 0.5498, offset: [-0.06, 0.0, 0.0]}
    trunk_upper: {along: 0.4934, offset: [-0.06, 0.0, 0.0]}
    head:        {along: 0.4998, offset: [-0.06, 0.0, 0.0]}
    r_thigh:     {along: 0.4095, offset: [0.0, -0.06, 0.0]}
    l_thigh:     {along: 0.4095, offset: [0.0, 0.06, 0.0]}
    r_shank:     {along: 0.4459, offset: [0.0, -0.06, 0.0]}
    l_shank:     {along: 0.4459, offset: [0.0, 0.06, 0.0]}
    r_foot:      {along: 0.2115, offset: [0.0, -0.0268, 0.034]}
    l_foot:      {along: 0.2115, offset: [0.0, 0.0268, 0.034]}
    r_upper_arm: {along: 0.5772, offset: [0.0, -0.06, 0.0]}
    l_upper_arm: {along: 0.5772, offset: [0.0, 0.06, 0.0]}
    r_forearm:   {along: 0.5112, offset: [0.0, -0.06, 0.0]}
    l_forearm:   {along: 0.5112, offset: [0.0, 0.06, 0.0]}
