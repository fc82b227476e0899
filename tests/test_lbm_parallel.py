"""One simulation on several devices (``jaxprint._lbm.parallel.sharded_run``) equals the single-device run.

Several CPU devices exist only if ``XLA_FLAGS=--xla_force_host_platform_device_count=N`` is set before JAX is
imported, so the sharded runs happen in a subprocess (4 virtual devices) that prints its results as JSON.
"""

import json
import os
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import pytest

from jaxprint import lbm
from jaxprint._lbm import parallel as par

# The nozzle exit (pub3): a velocity inlet, a no-slip nozzle, a free-slip strand (specular edge links) and a
# pressure outlet, 8 x 8 x 8 nodes, with a strongly shear-thinning Cross ink (BGK, generalized Newtonian
# relaxation with one Newton iteration: the cheapest step to compile with every code path of the cut), a per-node force field and all diagnostics: every kind of link crosses the cuts. The
# "halo" method cuts it along the flow axis z (4 slabs of 2 layers: the inlet and the outlet planes are cut
# off from the rest). A periodic D2Q9 box (no link tables) is run with both methods. float32 without x64
# (the library default). GSPMD (XLA's own partitioning of the unchanged step) is tested on the cheap box
# only, to save a heavy compilation (on the nozzle it differed by at most one ulp, 3e-8, when checked).
SCRIPT = textwrap.dedent(
    """
    import json
    import jax, jax.numpy as jnp, numpy as np
    from jaxprint import lbm
    from jaxprint._lbm import parallel as par
    from jaxprint.rheology import Cross

    geometry = lbm.nozzle_exit(3.0, 3, 3, axis=2)
    config = lbm.LBMConfig(geometry, newtonian=False, force_field=True, shear_rate_iterations=1)
    params = lbm.LBMParams(
        ink=Cross(eta0=0.3, K=20.0, alpha=0.8, eta_inf=0.003),
        boundary_velocity=jnp.asarray([[0.0, 0.0, 0.03]]),
        outlet_density=1.0,
    )
    rng = np.random.default_rng(0)
    field = jnp.asarray(1e-4 * rng.standard_normal((3,) + geometry.shape), jnp.float32)
    f0 = lbm.initial_state(config)
    steps = 12
    ref, ref_info = lbm.run(config, f0, params, steps, force_field=field)
    out = {"devices": len(jax.devices()), "shape": list(geometry.shape), "reference_max": float(jnp.max(ref))}
    f, info = par.sharded_run(config, f0, params, steps, devices=jax.devices(), axis=2, force_field=field,
                              method="halo")
    out["halo"] = {
        "max_abs_difference": float(jnp.max(jnp.abs(f - ref))),
        "bitwise_equal": bool(jnp.all(f == ref)),
        "diagnostics_equal": [float(a) == float(b) for a, b in zip(info, ref_info)],
        "shards": len(f.sharding.device_set),
        "spec": str(f.sharding.spec),
    }
    out["max_speed"] = float(ref_info.max_speed)
    # a fully periodic D2Q9 box (no link tables), cut along y: 3 populations cross each cut; both methods
    box = lbm.LBMConfig((6, 8), lattice="D2Q9", body_force=True)
    box_params = lbm.LBMParams(relaxation_time=0.7, body_force=jnp.asarray([1e-4, 2e-5]))
    g0 = lbm.initial_state(box, velocity=jnp.asarray(0.01 * rng.standard_normal((2, 6, 8))))
    g_ref, g_info = lbm.run(box, g0, box_params, 7)
    for method, n in (("halo", 4), ("gspmd", 2)):
        g, info = par.sharded_run(box, g0, box_params, 7, devices=jax.devices()[:n], axis=1, method=method)
        out["box_" + method] = {
            "max_abs_difference": float(jnp.max(jnp.abs(g - g_ref))),
            "bitwise_equal": bool(jnp.all(g == g_ref)),
            "diagnostics_equal": [float(a) == float(b) for a, b in zip(info, g_info)],
            "shards": len(g.sharding.device_set),
            "spec": str(g.sharding.spec),
        }
        out["box_reference_max"] = float(jnp.max(g_ref))
    print("RESULT " + json.dumps(out))
    """
)


@pytest.fixture(scope="module")
def sharded():
    env = dict(os.environ)
    env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=4").strip()
    env["JAX_PLATFORMS"] = "cpu"
    done = subprocess.run(
        [sys.executable, "-c", SCRIPT], env=env, capture_output=True, text=True, timeout=600, check=False
    )
    assert done.returncode == 0, done.stderr[-3000:]
    line = [x for x in done.stdout.splitlines() if x.startswith("RESULT ")][-1]
    return json.loads(line[len("RESULT ") :])


@pytest.mark.slow
@pytest.mark.parametrize(("case", "shards"), [("halo", 4), ("box_halo", 4), ("box_gspmd", 2)])
def test_sharded_run_equals_single_device(sharded, case, shards):
    assert sharded["devices"] == 4
    result = sharded[case]
    reference = sharded["box_reference_max" if case.startswith("box") else "reference_max"]
    # the same arithmetic at every node: equal to float32 round-off at most (1e-6 of the populations, which
    # are O(0.1)); measured: bitwise for the halo method, at most one ulp for GSPMD
    assert result["max_abs_difference"] <= 1e-6 * reference, result
    assert all(result["diagnostics_equal"]), result
    assert result["shards"] == shards
    assert sharded["max_speed"] > 0.02  # the nozzle flow is not trivial (inlet at 0.03)


@pytest.mark.slow
def test_halo_method_is_bitwise(sharded):
    # stronger than the tolerance above: the halo method runs exactly the single-device program on each slab
    # (the GSPMD partitioner re-fuses the whole step and may differ in the last bit at some nodes)
    assert sharded["halo"]["bitwise_equal"], sharded["halo"]
    assert sharded["box_halo"]["bitwise_equal"], sharded["box_halo"]


def test_argument_errors():
    config = lbm.LBMConfig((6, 4, 4))
    params = lbm.LBMParams(relaxation_time=0.8)
    f0 = lbm.initial_state(config)
    one = jax.devices()[:1]
    with pytest.raises(ValueError, match="divisible"):
        par.sharded_run(config, f0, params, 2, devices=one * 4, axis=0)
    with pytest.raises(ValueError, match="axis"):
        par.sharded_run(config, f0, params, 2, devices=one, axis=3)
    with pytest.raises(ValueError, match="num_steps"):
        par.sharded_run(config, f0, params, 0, devices=one)
    with pytest.raises(ValueError, match="method"):
        par.sharded_run(config, f0, params, 2, devices=one, method="mpi")
    with pytest.raises(ValueError, match="shape"):
        par.sharded_run(config, jnp.zeros((19, 4, 4, 4), jnp.float32), params, 2, devices=one)
    assert par.slab_sharding(config, one, axis=1).spec == jax.sharding.PartitionSpec(
        None, None, "lattice", None
    )
