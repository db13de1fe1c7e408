"""Tactile readout: the two pads' 4x4 x 3-axis maps from the pad-puller contacts, in newtons.

The paper's XELA sensors give, per taxel, a normal force and two shear forces. Here each pad is
built of 4 x 4 small boxes (sim/iiwa14_gripper.xml), so the contact points between pad and puller
already lie where the puller touches. A soft skin spreads a contact over neighbouring taxels: every
contact's force is shared among the 16 taxels with Gaussian weights (sigma = 3 mm, half the taxel
pitch) around the contact point, normalised so that the map's sum is the pad's total force. A
contact between two taxels lights both; a sliding puller moves the pattern smoothly.

Layout: ``tactile[finger, row, column, axis]``, finger 0 = left (+y of the gripper), 1 = right; row
0 nearest the palm, column 0 toward the gripper's -x (behind, toward the closed end at the start);
axis = (normal, shear_1, shear_2): the force the puller exerts on the skin, in the gripper frame:
normal pressing into the pad (>= 0), shear_1 along the gripper's x (the pull direction at the
start), shear_2 along the gripper's z (toward the fingertips). Pulling the puller forward drags the
skin backward, so shear_1 < 0; pushing it back flips the sign. Both fingers use the same shear axes.

Also returns, for the zipper law and ``load``: the net force of the pads on the puller and where it
acts.
"""

from dataclasses import dataclass

import mujoco
import numpy as np

TAXEL_PITCH = 0.006  # m, 4 x 4 taxels on a 24 mm pad (XELA uSkin patch)
SPREAD_SIGMA = 0.003  # m, Gaussian spread of a contact over neighbouring taxels (soft skin)
_CENTRES = (np.arange(4) - 1.5) * TAXEL_PITCH  # (4,) taxel centre coordinates on the pad


@dataclass
class PadReading:
    """One readout of both pads."""

    tactile: np.ndarray
    """(2, 4, 4, 3) float32, N: finger, row, column, (normal, shear_1, shear_2)."""
    force_on_puller: np.ndarray
    """(3,) N, world frame: the net force of both pads on the puller (its norm is ``load``)."""
    centroid: np.ndarray | None
    """(3,) world point where the pad forces act (normal-force weighted), None without contact."""
    normal: np.ndarray
    """(2,) N: total normal force per pad."""


class TactileSensor:
    """Reads both pads of a compiled scene (geoms ``taxel_{l,r}_{row}{col}`` and ``puller_tab``)."""

    def __init__(self, model: mujoco.MjModel):
        self.tab = model.geom("puller_tab").id
        self.finger_of = np.full(model.ngeom, -1, int)  # geom id -> finger (0, 1) or -1
        for f, side in enumerate("lr"):
            for r in range(4):
                for c in range(4):
                    self.finger_of[model.geom(f"taxel_{side}_{r}{c}").id] = f
        self.pad_body = [model.body("pad_l").id, model.body("pad_r").id]
        self.normal_sign = np.array([1.0, -1.0])  # skin's inward normal: -y (left), +y (right)

    def read(self, m: mujoco.MjModel, d: mujoco.MjData) -> PadReading:
        tactile = np.zeros((2, 4, 4, 3))
        ncon = d.ncon
        none = PadReading(tactile.astype(np.float32), np.zeros(3), None, np.zeros(2))
        if ncon == 0:
            return none
        con = d.contact
        g = con.geom[:ncon]  # (n, 2)
        is_tab0, is_tab1 = g[:, 0] == self.tab, g[:, 1] == self.tab
        other = np.where(is_tab0, g[:, 1], g[:, 0])
        finger = self.finger_of[other]
        keep = (is_tab0 | is_tab1) & (finger >= 0) & (con.efc_address[:ncon] >= 0)
        if not keep.any():
            return none
        idx = np.nonzero(keep)[0]
        adr = con.efc_address[idx]
        f_local = d.efc_force[adr[:, None] + np.arange(3)]  # (k, 3): normal, tangent 1, tangent 2
        frame = con.frame[idx].reshape(-1, 3, 3)  # rows: normal (geom0 -> geom1), t1, t2
        f_world = np.einsum("kij,ki->kj", frame, f_local)  # (k, 3) force on geom1 from geom0
        on_tab = np.where(is_tab1[idx], 1.0, -1.0)[:, None] * f_world  # (k, 3) force on the puller
        pos = con.pos[idx]  # (k, 3)
        fng = finger[idx]
        normal_tot = np.zeros(2)
        for f in (0, 1):
            sel = fng == f
            if not sel.any():
                continue
            rot = d.xmat[self.pad_body[f]].reshape(3, 3)  # pad axes = gripper axes
            rel = (pos[sel] - d.xpos[self.pad_body[f]]) @ rot  # (k, 3) contact point, pad frame
            f_skin = -on_tab[sel] @ rot  # (k, 3) force on the skin, pad frame
            axes = np.stack([self.normal_sign[f] * f_skin[:, 1], f_skin[:, 0], f_skin[:, 2]], 1)
            # Gaussian spread over the 4 x 4 taxel centres (rows along z, columns along x)
            wr = np.exp(-0.5 * ((rel[:, 2:3] - _CENTRES) / SPREAD_SIGMA) ** 2)  # (k, 4) rows
            wc = np.exp(-0.5 * ((rel[:, 0:1] - _CENTRES) / SPREAD_SIGMA) ** 2)  # (k, 4) columns
            w = wr[:, :, None] * wc[:, None, :]  # (k, 4, 4)
            w /= w.sum(axis=(1, 2), keepdims=True)
            tactile[f] = np.einsum("krc,ka->rca", w, axes)  # (4, 4, 3)
            normal_tot[f] = axes[:, 0].sum()
        wn = np.abs(f_local[:, 0])
        centroid = (pos * wn[:, None]).sum(0) / wn.sum() if wn.sum() > 1e-9 else None
        return PadReading(tactile.astype(np.float32), on_tab.sum(0), centroid, normal_tot)
