# Body segment inertial parameters (BSIP) and the joint-centre geometry of the human model.
#
# Source of the segment table: P. de Leva (1996), "Adjustments to Zatsiorsky-Seluyanov's segment
# inertia parameters", J. Biomech. 29(9):1223-1230, Table 4 (male and female columns). The values
# below are transcribed from that table from memory of it (no copy of the paper is in the
# repository); the tests check the internal consistency that the table has (UPT + MPT + LPT =
# trunk in mass and length; the male mass fractions sum to 100.00 %).
#
# Units: length_mm in mm at the reference stature; mass_pct in % of body mass; com_pct in % of
# the segment length measured from the `origin` landmark toward the `end` landmark; radii of
# gyration r_*_pct in % of the segment length, about the segment COM.
# Axes of the radii (de Leva's column names are anatomical axes): sagittal = the antero-posterior
# axis (x in our frames), transverse = the medio-lateral axis (y), longitudinal = the segment's
# long axis. Evidence for this reading from the table itself: the wide, short upper trunk has
# r_sagittal 50.5 % > r_transverse 32.0 % (rotation about the AP axis spreads its width), while
# the deep, narrow head has r_sagittal 30.3 % < r_transverse 31.5 %.
# For the foot the long axis is x (heel to toe), transverse is y, so sagittal is the vertical z.
#
# Landmarks: VERTEX, CERV (C7 cervicale), XYPH (xyphion), OMPH (omphalion), MIDH (midpoint of
# the hip joint centres), HJC, KJC, LMAL (lateral malleolus = our ankle joint centre), HEEL,
# TTIP (tip of the longest toe), SJC, EJC, WJC, MET3 (3rd metacarpale).

reference:  # de Leva (1996) Table 4 reference subjects (stature mm, body mass kg)
  male: {stature_mm: 1741.0, mass_kg: 73.0}
  female: {stature_mm: 1735.0, mass_kg: 61.9}

# de Leva segments. `origin`/`end` as in Table 4. Contract-name mapping happens in subject.py:
# LPT -> pelvis, MPT -> trunk_mid, UPT -> trunk_upper, forearm + hand -> forearm (lumped).
segments:
  head:
    origin: VERTEX
    end: CERV
    male:   {length_mm: 242.9, mass_pct: 6.94, com_pct: 50.02, r_sagittal_pct: 30.3, r_transverse_pct: 31.5, r_longitudinal_pct: 26.1}
    female: {length_mm: 243.7, mass_pct: 6.68, com_pct: 48.41, r_sagittal_pct: 27.1, r_transverse_pct: 29.5, r_longitudinal_pct: 26.1}
  upper_trunk:  # UPT
    origin: CERV
    end: XYPH
    male:   {length_mm: 242.1, mass_pct: 15.96, com_pct: 50.66, r_sagittal_pct: 50.5, r_transverse_pct: 32.0, r_longitudinal_pct: 46.5}
    female: {length_mm: 228.0, mass_pct: 15.45, com_pct: 50.50, r_sagittal_pct: 46.6, r_transverse_pct: 31.4, r_longitudinal_pct: 44.9}
  middle_trunk:  # MPT
    origin: XYPH
    end: OMPH
    male:   {length_mm: 215.5, mass_pct: 16.33, com_pct: 45.02, r_sagittal_pct: 48.2, r_transverse_pct: 38.3, r_longitudinal_pct: 46.8}
    female: {length_mm: 205.3, mass_pct: 14.65, com_pct: 45.12, r_sagittal_pct: 43.3, r_transverse_pct: 35.4, r_longitudinal_pct: 41.5}
  lower_trunk:  # LPT
    origin: OMPH
    end: MIDH
    male:   {length_mm: 145.7, mass_pct: 11.17, com_pct: 61.15, r_sagittal_pct: 61.5, r_transverse_pct: 55.1, r_longitudinal_pct: 58.7}
    female: {length_mm: 181.5, mass_pct: 12.47, com_pct: 49.20, r_sagittal_pct: 43.3, r_transverse_pct: 40.2, r_longitudinal_pct: 44.4}
  upper_arm:
    origin: SJC
    end: EJC
    male:   {length_mm: 281.7, mass_pct: 2.71, com_pct: 57.72, r_sagittal_pct: 28.5, r_transverse_pct: 26.9, r_longitudinal_pct: 15.8}
    female: {length_mm: 275.1, mass_pct: 2.55, com_pct: 57.54, r_sagittal_pct: 27.8, r_transverse_pct: 26.0, r_longitudinal_pct: 14.8}
  forearm:
    origin: EJC
    end: WJC
    male:   {length_mm: 268.9, mass_pct: 1.62, com_pct: 45.74, r_sagittal_pct: 27.6, r_transverse_pct: 26.5, r_longitudinal_pct: 12.1}
    female: {length_mm: 264.3, mass_pct: 1.38, com_pct: 45.59, r_sagittal_pct: 26.1, r_transverse_pct: 25.7, r_longitudinal_pct: 9.4}
  hand:
    origin: WJC
    end: MET3
    male:   {length_mm: 86.2, mass_pct: 0.61, com_pct: 79.00, r_sagittal_pct: 62.8, r_transverse_pct: 51.3, r_longitudinal_pct: 40.1}
    female: {length_mm: 78.0, mass_pct: 0.56, com_pct: 74.74, r_sagittal_pct: 53.1, r_transverse_pct: 45.4, r_longitudinal_pct: 33.5}
  thigh:
    origin: HJC
    end: KJC
    male:   {length_mm: 422.2, mass_pct: 14.16, com_pct: 40.95, r_sagittal_pct: 32.9, r_transverse_pct: 32.9, r_longitudinal_pct: 14.9}
    female: {length_mm: 368.5, mass_pct: 14.78, com_pct: 36.12, r_sagittal_pct: 36.9, r_transverse_pct: 36.4, r_longitudinal_pct: 16.2}
  shank:
    origin: KJC
    end: LMAL
    male:   {length_mm: 434.0, mass_pct: 4.33, com_pct: 44.59, r_sagittal_pct: 25.5, r_transverse_pct: 24.9, r_longitudinal_pct: 10.3}
    female: {length_mm: 432.3, mass_pct: 4.81, com_pct: 44.16, r_sagittal_pct: 27.1, r_transverse_pct: 26.7, r_longitudinal_pct: 9.3}
  foot:
    origin: HEEL
    end: TTIP
    male:   {length_mm: 258.1, mass_pct: 1.37, com_pct: 44.15, r_sagittal_pct: 25.7, r_transverse_pct: 24.5, r_longitudinal_pct: 12.4}
    female: {length_mm: 228.3, mass_pct: 1.29, com_pct: 40.14, r_sagittal_pct: 29.9, r_transverse_pct: 27.9, r_longitudinal_pct: 13.9}

# Joint-centre placement that de Leva's Table 4 does not give. These are modelling choices,
# stated as fractions of stature so that they scale with the subject:
geometry:
  # Half the distance between the hip joint centres. Inter-HJC distance is about 0.17-0.18 m in
  # adult males (Bell et al. 1990, J. Biomech. 23:617, pelvic width regressions); 0.05 H gives
  # 0.174 m at de Leva's male stature.
  hip_half_width_per_height: 0.050
  # Shoulder joint centre: lateral half-distance and drop below CERV (C7). Biacromial breadth
  # is about 0.23 H (Drillis & Contini 1966 proportions, as in Winter 2009, Fig. 4.1); the
  # glenohumeral centre lies medial to the acromion, so 0.10 H lateral; 0.045 H below C7.
  shoulder_half_width_per_height: 0.100
  shoulder_drop_below_cerv_per_height: 0.045
  # Ankle joint centre (LMAL) ahead of the heel, as a fraction of foot length (heel-to-toe).
  # Chosen: 0.23 (the malleoli sit roughly a quarter of the foot length in front of the heel).
  ankle_from_heel_per_foot_length: 0.23
  # The ankle height is NOT a parameter: it is the residual stature - (shank + thigh + LPT + MPT
  # + UPT + head), so that the vertex sits exactly at the stature in the neutral posture with
  # the de Leva segment lengths stacked vertically (39 mm for the male reference, 76 mm female).
  # Foot COM height above the sole: half the ankle height (de Leva gives only the heel-toe
  # position of the COM).
  foot_com_height_per_ankle_height: 0.5
  # Sole contact points: half width of the sole grid across the foot. Foot breadth is about
  # 0.055 H (Drillis & Contini 1966, in Winter 2009, Fig. 4.1); the grid sits inside the outline.
  sole_half_width_per_height: 0.025
  # Grip point of the lumped hand in the forearm frame: WJC + this fraction of the hand length.
  grip_per_hand_length: 0.5
  # Posterior thigh surface (for the chair pad and contact): depth behind the femur axis, as a
  # fraction of thigh length. A thigh of 0.42 m has a posterior surface about 0.07 m behind the
  # HJC-KJC line at mid-thigh (half of a ~0.15 m sagittal thigh depth).
  thigh_posterior_depth_per_thigh_length: 0.17
