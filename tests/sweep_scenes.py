"""Tiny scenes and measures for the sweep tests, in a module of their own so that the worker
processes of a ProcessPoolExecutor or a Dask cluster can import them by name."""

import granular as gr


def gas(seed, restitution):
    """A heated gas of 200 grains: about 2500 events per unit of time."""
    return gr.Scene.heated_gas(n=200, packing_fraction=0.1, restitution=restitution, seed=seed)


def layer(gamma):
    """A small rough layer (72 grains) on a plate shaken at Γ = gamma, f* = 0.3."""
    return gr.Scene.vibrated_layer(lx=6, ly=4, depth=3, gamma=gamma, f_star=0.3, seed=2)


def speeds(sim):
    """Several rows per point: every grain's speed."""
    import numpy as np

    snap = sim.snapshot()
    return {"grain": snap.ids, "speed": np.linalg.norm(snap.velocities, axis=1), "time": sim.time}


def fails_at_seed_2(seed, restitution):
    if seed == 2:
        raise ValueError("no scene for seed 2")
    return gas(seed, restitution)
