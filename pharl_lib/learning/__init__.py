"""Paper §3.3 and §4.4: encoder, augmented views, objectives (Eq. 3-7), memory bank, samplers, trainer.

``model``       PHARLEncoder (ResNet-18 per frame, torchvision names), load_backbone_weights
``views``       two_views / augment / to_model_input (batched, generator-driven)
``objectives``  build_relations, motion_loss (Eq. 1/5), physics_loss (Eq. 7), physics_chance, variance_loss,
                lambda_phys_at
``bank``        MemoryBank (FIFO with metadata, frozen mode)
``sampler``     TrajectoryBatchSampler (plain / physics-stratified)
``methods``     MethodSpec and METHODS, the table of every method and reference; get_method
``run_data``    prepare_data (a run's windows as codes and splits), batch_meta
``step``        train_step (one optimiser step), pharl_loss, check_finite, NonFiniteLoss
``train``       train_run, physics_chance_replay
``inference``   load_encoder, embed_clips
"""
from .bank import MemoryBank
from .inference import embed_clips, load_encoder
from .methods import METHODS, MethodSpec, get_method
from .model import PHARLEncoder, load_backbone_weights
from .objectives import (Candidates, build_relations, lambda_phys_at, motion_loss, pharl_objective,
                         physics_chance, physics_loss, variance_loss)
from .sampler import TrajectoryBatchSampler
from .step import NonFiniteLoss, train_step
from .train import RunDirMismatch, physics_chance_replay, train_run
from .views import ViewConfig, augment, to_model_input, two_views

__all__ = ["MemoryBank", "PHARLEncoder", "load_backbone_weights", "Candidates", "build_relations",
           "lambda_phys_at", "motion_loss", "pharl_objective", "physics_chance", "physics_chance_replay",
           "physics_loss", "train_step", "variance_loss",
           "TrajectoryBatchSampler", "METHODS", "MethodSpec", "NonFiniteLoss", "RunDirMismatch", "embed_clips",
           "get_method", "load_encoder", "train_run", "ViewConfig", "augment", "to_model_input", "two_views"]
