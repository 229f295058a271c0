"""CI-sized learning: from scratch, the trainer learns within 80 grasps to grasp the block rather
than the empty table. Each scene also holds a bright flat decoy patch (table, no height) that the
untrained net goes for; half the training grasps use the object mask (the exploration aid), the
evaluation never does, so success there means the Q maps themselves learned where the block is."""
import pytest

from vpg_perception.cell_config import load_cell_config
from vpg_policy.config import PolicyConfig
from vpg_policy.synthetic import grasp_learning_run
from vpg_policy.trainer import Trainer

CELL = load_cell_config()


@pytest.mark.slow
@pytest.mark.timeout(900)  # 27 s at load 4 on the 2-core VM (passive OpenMP waits: vpg_policy imported before torch)
def test_trainer_learns_to_grasp_the_block_not_the_table():
    # The mask of the 2026-12-15 default (2 cm round the block): this is about the learner, and a
    # wider mask (the 5 cm default, for pushes) only leaves more table cells to unlearn.
    trainer = Trainer(PolicyConfig(mask_dilation_m=0.02))
    kwargs = dict(workspace=CELL.workspace, resolution_m=CELL.heightmap_resolution, eval_scenes=10, decoy=True)
    untrained = grasp_learning_run(trainer, 0, **kwargs)
    curve = grasp_learning_run(trainer, 80, mask_probability=0.5, **kwargs)
    assert untrained[-1][1] <= 0.2, untrained
    assert curve[-1][1] >= 0.8, curve
