import pytest

pytest.importorskip("plantbox", reason="CPlantBox (pip install rootscope[sim]) not installed")


@pytest.fixture(scope="session")
def small_dataset(tmp_path_factory):
    """The `small` preset made once, in parallel (2 workers), for the whole session."""
    from rootscope.simulation import generate_dataset

    out = tmp_path_factory.mktemp("sim_small")
    calls = []
    res = generate_dataset(
        out, preset="small", seed=0, scanner="realistic", workers=2, progress=lambda *a: calls.append(a)
    )
    return out, res, calls
