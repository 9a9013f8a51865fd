"""Networks: the latent controller, the residual-latent actor and the teachers' target-residual actor."""

from tacbpm.models.latent_controller import LatentCfg, LatentController
from tacbpm.models.model_cfg import build_model, serialize_model_cfg
from tacbpm.models.target_residual import TargetResidualMLPModel

__all__ = ["LatentCfg", "LatentController", "TargetResidualMLPModel", "build_model", "serialize_model_cfg"]
