"""Matplotlib drawing of a trajectory: a 2-D top view and a 3-D view, users and the BS marked."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray


def draw_trajectory(
    fig: object,
    planned: Sequence[NDArray[np.float64]] | NDArray[np.float64],
    actual: Sequence[NDArray[np.float64]] | NDArray[np.float64],
    users: NDArray[np.float64],
    bs: NDArray[np.float64],
    box_lo: NDArray[np.float64],
    box_hi: NDArray[np.float64],
    title: str = "",
    association: NDArray[np.int64] | None = None,
) -> None:
    """Draw onto ``fig`` (a matplotlib Figure): planned (M, 3) per slot as lines, actual as dots; each UAV in its
    own colour, and (given the last slot's ``association``) each user in the colour of the UAV serving it."""
    fig.clf()  # type: ignore[attr-defined]
    ax2 = fig.add_subplot(1, 2, 1)  # type: ignore[attr-defined]
    ax3 = fig.add_subplot(1, 2, 2, projection="3d")  # type: ignore[attr-defined]
    p = np.asarray(planned)  # (T, M, 3)
    a = np.asarray(actual) if len(actual) else np.zeros((0,) + p.shape[1:])
    several = p.shape[1] > 1
    uav_colour = [f"C{m}" for m in range(p.shape[1])] if several else ["tab:blue"]
    user_colour = [uav_colour[m] for m in association] if several and association is not None else "tab:green"
    ax2.scatter(users[:, 0], users[:, 1], marker="^", c=user_colour, label="users")
    ax2.scatter([bs[0]], [bs[1]], marker="s", s=80, c="tab:red", label="BS")
    ax3.scatter(users[:, 0], users[:, 1], users[:, 2], marker="^", c=user_colour)
    ax3.scatter([bs[0]], [bs[1]], [bs[2]], marker="s", s=80, c="tab:red")
    for m in range(p.shape[1]):
        c = uav_colour[m]
        name = f"UAV {m}" if several else "UAV"
        ax2.plot(p[:, m, 0], p[:, m, 1], "-", c=c, label=f"{name} planned")
        ax3.plot(p[:, m, 0], p[:, m, 1], p[:, m, 2], "-", c=c)
        ax2.plot(p[-1:, m, 0], p[-1:, m, 1], "o", c=c, ms=8)
        if len(a):
            actual_c = c if several else "tab:orange"
            ax2.plot(
                a[:, m, 0], a[:, m, 1], ".", c=actual_c, ms=4, label=f"{name} actual" if m == 0 or not several else None
            )
            ax3.plot(a[:, m, 0], a[:, m, 1], a[:, m, 2], ".", c=actual_c, ms=3)
    ax2.set(xlim=(box_lo[0], box_hi[0]), ylim=(box_lo[1], box_hi[1]), xlabel="x (m)", ylabel="y (m)", aspect="equal")
    ax2.legend(loc="upper left", fontsize=7)
    ax3.set(xlim=(box_lo[0], box_hi[0]), ylim=(box_lo[1], box_hi[1]), zlim=(0, box_hi[2]))
    ax3.set_xlabel("x (m)")
    ax3.set_ylabel("y (m)")
    ax3.set_zlabel("H (m)")
    if title:
        fig.suptitle(title)  # type: ignore[attr-defined]


def figure_to_rgb(fig: object) -> NDArray[np.uint8]:
    """H x W x 3 uint8 pixels of a drawn Agg figure."""
    canvas = fig.canvas  # type: ignore[attr-defined]
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()
