"""The SAM2 segmenter: the official ``sam2`` package, one point prompt per mask (paper, Sec. III-A).

The image goes through SAM2's image encoder once; every prompt is then decoded on its own (all
prompts in one batch, one object each), SAM2's three candidate masks per prompt reduced to the
one with the highest predicted IoU, which is its score. The pre-processing is SAM2's own
(resize to the model's square input, ImageNet normalisation), written here with torch alone:
``SAM2ImagePredictor`` imports torchvision, which has no build matching the CPU torch 2.13.0
this project pins.

Install: ``make setup-sam2`` (torch 2.13.0 CPU, hydra-core, iopath, then ``sam2`` without its
declared dependencies, which would pull torchvision). Weights are the user's: ``--checkpoint``
with the matching ``--model-config`` (e.g. ``configs/sam2.1/sam2.1_hiera_t.yaml`` for
``sam2.1_hiera_tiny.pt``); nothing is downloaded. The device is CUDA when present.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dlo.config import field
from dlo.errors import InputError

INSTALL_HINT = (
    "the sam2 backend needs the sam2 extra: make setup-sam2 "
    "(pip install torch==2.13.0 hydra-core iopath && pip install --no-deps sam2==1.1.0)"
)
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


@dataclass
class Sam2Config:
    checkpoint: str = field("", "SAM2 checkpoint (.pt) — the user's file; nothing is downloaded")
    model_config: str = field("configs/sam2.1/sam2.1_hiera_t.yaml", "SAM2 model config matching the checkpoint")
    device: str = field("auto", "auto (CUDA when present), cpu or cuda", choices=("auto", "cpu", "cuda"))
    random_weights: bool = field(False, "build the model without weights (tests and benchmarks only)")


def prompt_coordinates(points_xy: np.ndarray, height: int, width: int, model_size: int) -> np.ndarray:
    """Pixel prompts (x then y) -> SAM2's input frame: the image is resized to model_size squared."""
    pts = np.asarray(points_xy, dtype=np.float64)
    return np.column_stack([pts[:, 0] / width * model_size, pts[:, 1] / height * model_size])


class Sam2Segmenter:
    def __init__(self, config: Sam2Config):
        try:
            import torch
            from sam2.build_sam import build_sam2
        except ImportError:
            raise InputError(INSTALL_HINT) from None
        if not config.random_weights:
            if not config.checkpoint:
                raise InputError("the sam2 backend needs --checkpoint (a SAM2 .pt file) and its --model-config")
            if not Path(config.checkpoint).is_file():
                raise InputError(f"{config.checkpoint}: no such SAM2 checkpoint")
        device = config.device
        if device == "auto":
            device = "cuda" if torch.cuda.is_available() else "cpu"
        try:
            self.model = build_sam2(config.model_config, ckpt_path=config.checkpoint or None, device=device)
        except Exception as e:  # hydra and torch report bad configs and checkpoints in many ways
            raise InputError(f"cannot build SAM2 from {config.model_config!r}: {type(e).__name__}: {e}") from None
        self.model.eval()
        self.device = torch.device(device)
        self.size = int(self.model.image_size)
        self._features = None
        self._hw = None

    def set_image(self, rgb: np.ndarray) -> None:
        import torch
        import torch.nn.functional as F

        H, W = rgb.shape[:2]
        with torch.inference_mode():
            x = torch.from_numpy(np.ascontiguousarray(rgb)).to(self.device).permute(2, 0, 1)[None].float() / 255.0
            x = F.interpolate(x, size=(self.size, self.size), mode="bilinear", align_corners=False, antialias=True)
            mean = torch.tensor(IMAGENET_MEAN, device=self.device).view(1, 3, 1, 1)
            std = torch.tensor(IMAGENET_STD, device=self.device).view(1, 3, 1, 1)
            backbone = self.model.forward_image((x - mean) / std)
            _, feats, _, _ = self.model._prepare_backbone_features(backbone)
            if self.model.directly_add_no_mem_embed:
                feats[-1] = feats[-1] + self.model.no_mem_embed
            sizes = [(self.size // s, self.size // s) for s in (4, 8, 16)]
            maps = [f.permute(1, 2, 0).reshape(1, -1, *hw) for f, hw in zip(feats, sizes)]
        self._features = {"image_embed": maps[-1], "high_res": maps[:-1]}
        self._hw = (H, W)

    def predict(self, points_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One mask (H x W bool) and score per point prompt."""
        import torch
        import torch.nn.functional as F

        if self._features is None:
            raise RuntimeError("set_image first")
        H, W = self._hw
        n = len(points_xy)
        if n == 0:
            return np.zeros((0, H, W), bool), np.zeros(0)
        coords = prompt_coordinates(points_xy, H, W, self.size)
        with torch.inference_mode():
            pts = torch.as_tensor(coords, dtype=torch.float32, device=self.device)[:, None, :]
            labels = torch.ones((n, 1), dtype=torch.int32, device=self.device)
            sparse, dense = self.model.sam_prompt_encoder(points=(pts, labels), boxes=None, masks=None)
            low_res, iou, _, _ = self.model.sam_mask_decoder(
                image_embeddings=self._features["image_embed"],
                image_pe=self.model.sam_prompt_encoder.get_dense_pe(),
                sparse_prompt_embeddings=sparse,
                dense_prompt_embeddings=dense,
                multimask_output=True,
                repeat_image=True,
                high_res_features=self._features["high_res"],
            )
            best = iou.argmax(dim=1)
            rows = torch.arange(n, device=self.device)
            logits = low_res[rows, best][:, None]
            masks = F.interpolate(logits, size=(H, W), mode="bilinear", align_corners=False)[:, 0] > 0
            scores = iou[rows, best]
        return masks.cpu().numpy(), scores.float().cpu().numpy()
