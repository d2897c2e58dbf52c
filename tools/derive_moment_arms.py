"""Derive config/muscles.yaml's leg moment-arm polynomials from Rajagopal et al. 2016's model.

Not part of the suite (it needs the model file, which the project does not ship): the record of
how the numbers in config/muscles.yaml were made, to re-run when they are questioned.

    python tools/derive_moment_arms.py Rajagopal2015.osim   # OpenSim 4.6 (pip install opensim)

Each muscle's moment arm about hip_flexion_r, knee_angle_r and ankle_angle_r is computed with
OpenSim (Muscle.computeMomentArm) on a grid of that coordinate while the others sit at a seated
posture (hip 80 deg, knee 80 deg, ankle 0); a lumped group's arm is the F0-weighted mean of its
members'; r(q) = c0 + c1 q + c2 q^2 + c3 q^3 is its least-squares cubic (q in rad). OpenSim's signs
are the suite's: positive = the muscle's tension drives the coordinate positive (flexion,
dorsiflexion); Rajagopal's knee_angle_r is positive in flexion. Prints the YAML lines.

    python tools/derive_moment_arms.py Rajagopal2015.osim --separate

prints every member of the groups as its own muscle instead (Rajagopal's paths one by one, plus
addmagProx_r, which the adductor-magnus group leaves out): the experiment of docs/chair.md's
gastrocnemius note. Under a polynomial criterion of power p a lump of n paths is not the n paths
(a path's force grows as F0^(p/(p-1))), so splitting changes how a demand is shared.
"""

import sys

import numpy as np

SEATED = {"hip_flexion_r": 80.0, "knee_angle_r": 80.0, "ankle_angle_r": 0.0}
GRID_DEG = {"hip_flexion_r": np.arange(-10, 121, 5), "knee_angle_r": np.arange(0, 121, 5),
            "ankle_angle_r": np.arange(-30, 31, 5)}
OURS = {"hip_flexion_r": "hip_flexion", "knee_angle_r": "knee_flexion", "ankle_angle_r": "ankle_dorsiflexion"}
GROUPS = {
    "vastus_lateralis": ["vaslat_r"], "vastus_medialis": ["vasmed_r"], "vastus_intermedius": ["vasint_r"],
    "rectus_femoris": ["recfem_r"], "hamstrings": ["bflh_r", "semimem_r", "semiten_r"],
    "biceps_femoris_short": ["bfsh_r"], "gluteus_maximus": ["glmax1_r", "glmax2_r", "glmax3_r"],
    "adductor_magnus": ["addmagDist_r", "addmagIsch_r", "addmagMid_r"], "iliopsoas": ["iliacus_r", "psoas_r"],
    "gastrocnemius": ["gasmed_r", "gaslat_r"], "soleus": ["soleus_r"], "tibialis_anterior": ["tibant_r"],
}


def separate(groups: dict[str, list[str]]) -> dict[str, list[str]]:
    """Each member of each group as its own entry (named by its Rajagopal path), addmagProx_r added."""
    members = [m for ms in groups.values() for m in ms]
    members.insert(members.index("addmagMid_r") + 1, "addmagProx_r")
    return {m.removesuffix("_r"): [m] for m in members}


def main(path: str, groups: dict[str, list[str]] = GROUPS) -> None:
    import opensim as osim

    model = osim.Model(path)
    state = model.initSystem()
    coords, muscles = model.getCoordinateSet(), model.getMuscles()
    for group, members in groups.items():
        f0 = np.array([muscles.get(m).getMaxIsometricForce() for m in members])
        print(f"  {group}:  # F0 {f0.sum():.0f} N = " + " + ".join(f"{m} {f:.0f}" for m, f in zip(members, f0)))
        for coord, grid in GRID_DEG.items():
            arms = np.zeros((len(grid), len(members)))
            for i, q in enumerate(np.radians(grid)):
                for name, value in SEATED.items():
                    coords.get(name).setValue(state, np.radians(value), False)
                coords.get(coord).setValue(state, float(q), False)
                model.assemble(state)  # the patella and knee_angle_r_beta follow their couplers
                model.realizePosition(state)
                arms[i] = [muscles.get(m).computeMomentArm(state, coords.get(coord)) for m in members]
            mean = arms @ f0 / f0.sum()
            if np.abs(mean).max() < 0.005:
                continue
            coefficients = np.polyfit(np.radians(grid), mean, 3)[::-1]  # c0 first
            fit = np.polynomial.polynomial.polyval(np.radians(grid), coefficients)
            listed = ", ".join(f"{c:.4f}" for c in coefficients)
            print(f"    {OURS[coord]}: [{listed}]  # {grid[0]}..{grid[-1]} deg, "
                  f"{100 * mean.min():.1f}..{100 * mean.max():.1f} cm, fit rms {1000 * np.sqrt(np.mean((fit - mean) ** 2)):.1f} mm")


if __name__ == "__main__":
    main(sys.argv[1], separate(GROUPS) if "--separate" in sys.argv[2:] else GROUPS)
