"""Batches spread over the devices of this host: a one-axis ``Mesh`` and ``shard_map``.

A batch (the starts of one problem, or the problems x starts rows of many) is split along its
leading axis into one equal block per device. A row count that does not divide the device
count is padded with copies of the first row, and the padding is dropped from the output.
Every device runs the same per-row program as the one-device path on its block: rows do not
talk to each other (each start's solver loop ends on its own), so the results are those of
the unsharded call, up to the floating-point grouping of a different batch size.

Only the devices of this process are used (``jax.local_devices()``): across hosts each
process plans its own share of a batch file (:mod:`smoothcurve.jobs.distributed`), so no
collective is ever needed.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from .._core.jit import jit
from .._core.validate import array_module

AXIS = "batch"
_programs: dict = {}  # (fn, static, devices, shapes) -> compiled program, for this process


def resolve_devices(devices) -> list:
    """The devices a batch runs on: ``devices`` (a sequence of JAX devices, or an int: the
    first that many local devices), or every local device when None."""
    local = jax.local_devices()
    if devices is None:
        return local
    if isinstance(devices, int) and not isinstance(devices, bool):
        if not 1 <= devices <= len(local):
            raise ValueError(f"devices={devices}: this process has {len(local)} local devices")
        return local[:devices]
    devices = list(devices)
    if not devices or not all(isinstance(d, jax.Device) for d in devices):
        raise ValueError("devices must be None, an int or a non-empty sequence of jax devices")
    if len(set(devices)) != len(devices):
        raise ValueError("devices must not repeat a device")
    missing = [d for d in devices if d not in local]
    if missing:
        raise ValueError(f"devices {missing} are not local to this process")
    return devices


def pad_rows(tree, multiple: int):
    """Pad every leaf's leading axis (n rows) to a multiple of ``multiple`` with copies of row
    0; returns (padded tree, n)."""
    n = jax.tree.leaves(tree)[0].shape[0]
    extra = -n % multiple
    if extra == 0:
        return tree, n

    def pad(a):
        xp = array_module(a)
        a = xp.asarray(a)
        return xp.concatenate([a, xp.broadcast_to(a[:1], (extra, *a.shape[1:]))])

    return jax.tree.map(pad, tree), n


def run_sharded(fn, replicated, rows, static: dict, devices):
    """``fn(*replicated, rows, **static)`` with ``rows`` (a pytree of arrays, leading axis the
    batch) split over ``devices`` and ``replicated`` (a tuple of pytrees) copied to each.

    ``fn`` must map its rows independently (a ``vmap``): its outputs have the same leading axis.
    Returns (outputs as numpy, compile seconds, run seconds).
    """
    import time

    padded, n = pad_rows(rows, len(devices))
    mesh = Mesh(np.asarray(devices), (AXIS,))
    # shard_map sees flat leaves: specs built as a tree would run the dataclasses' checks
    rep_leaves, rep_tree = jax.tree.flatten(replicated)
    row_leaves, row_tree = jax.tree.flatten(padded)

    def local(rep, block):
        rep, block = jax.tree.unflatten(rep_tree, rep), jax.tree.unflatten(row_tree, block)
        return fn(*rep, block, **static)

    mapped = jax.shard_map(
        local,
        mesh=mesh,
        in_specs=([PartitionSpec()] * len(rep_leaves), [PartitionSpec(AXIS)] * len(row_leaves)),
        out_specs=PartitionSpec(AXIS),
        check_vma=False,
    )
    shapes = tuple((np.shape(x), str(jnp.asarray(x).dtype)) for x in rep_leaves + row_leaves)
    key = (fn.__name__, repr(sorted(static.items())), tuple(map(str, devices)), shapes)
    key += (str(rep_tree), str(row_tree))
    # placed on the mesh: a leaf already committed to one device (a scalar computed there)
    # would otherwise clash with the mesh ("incompatible devices")
    rep_sharding, row_sharding = (
        NamedSharding(mesh, PartitionSpec()),
        NamedSharding(mesh, PartitionSpec(AXIS)),
    )
    args = (
        [jax.device_put(x, rep_sharding) for x in rep_leaves],
        [jax.device_put(x, row_sharding) for x in row_leaves],
    )
    t0 = time.perf_counter()
    program = _programs.get(key)
    if program is None:
        program = _programs[key] = jit(mapped).lower(*args).compile()
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    out = jax.block_until_ready(program(*args))
    run_s = time.perf_counter() - t0
    return jax.tree.map(lambda a: np.asarray(a)[:n], out), compile_s, run_s
