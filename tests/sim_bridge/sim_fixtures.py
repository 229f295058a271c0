"""Fixtures of the sim-bridge tests (a module, not a conftest.py, so ``from conftest import`` in the
graph tests still finds the shared tests/conftest.py); import them into each test module."""
import pytest


@pytest.fixture
def cell():
    from vpg_sim_bridge.cell import default_cell

    sim = default_cell()
    yield sim
    sim.close()


@pytest.fixture
def lone_cube_case(tmp_path):
    """A test-case file holding one 5 cm cube resting at (-0.5, 0, 0.025), faces along the axes."""
    path = tmp_path / "lone_cube.txt"
    # Rx(0) Ry(pi/2) Rz(0) undoes 4.obj's frame fit to the identity rotation up to the cube's symmetry.
    path.write_text("4.obj 0.35 0.63 0.31 -0.5 0.0 0.025 0 0 0\n")
    return path
