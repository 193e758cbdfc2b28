"""A sweep on a local Ray cluster (two CPUs) gives the same table as on threads, and a bad
design is refused before any task starts."""

import pandas as pd
import pytest
import ray

import pamexo


@pytest.fixture(scope="module")
def cluster():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def test_a_ray_sweep_equals_the_threaded_one(cluster):
    design = pamexo.LatinHypercube(
        24,
        {
            "joints.fe.wrist_stiffness_n_m_per_rad": pamexo.LogUniform(0.1, 5.0),
            "muscle.force_scale_per_muscle.fe_ext": pamexo.Normal(1.0, 0.05, low=0.5),
        },
        seed=2,
    )
    on_ray = pamexo.sweep("wrist-paper-ta0.3", design, backend="ray", chunk_size=5)
    on_threads = pamexo.sweep("wrist-paper-ta0.3", design, backend="threads")
    assert len(on_ray) == 24
    assert (on_ray["status"] == "ok").all()
    pd.testing.assert_frame_equal(on_ray, on_threads)


def test_a_bad_design_is_refused_before_any_task(cluster):
    with pytest.raises(ValueError, match="point 0"):
        pamexo.sweep(
            "wrist-paper-ta0.3",
            {"joints.fe.inertia_kg_m2": [-1.0]},
            backend="ray",
        )
