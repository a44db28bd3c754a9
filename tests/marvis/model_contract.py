"""The contract every marvis segmentation model passes: MARVIS and the baselines (tests/marvis/test_baselines.py).

Subclass ModelContract in a Test* class and define `make_model()` and `in_channels`; pytest
then runs every check below on that model. One forward contract for all of them:
B x in_channels x H x W float in, B x 1 x H x W logits out (positive = virtual), any H and W.
"""

import pytest
import torch
import torch.nn.functional as F
from torch import nn


class ModelContract:
    in_channels: int
    # Large BatchNorm'd encoders (the baselines) need a gentler rate and more steps to fit one batch.
    fit_learning_rate: float = 1e-2
    fit_steps: int = 30

    def make_model(self) -> nn.Module:
        raise NotImplementedError

    @pytest.fixture
    def model(self) -> nn.Module:
        torch.manual_seed(0)
        return self.make_model()

    def batch(self, batch: int = 2, height: int = 64, width: int = 96, seed: int = 1) -> torch.Tensor:
        """Smooth random inputs (bilinearly upsampled noise), like images rather than pixel noise."""
        generator = torch.Generator().manual_seed(seed)
        coarse = torch.rand(batch, self.in_channels, max(1, height // 8), max(1, width // 8), generator=generator)
        return F.interpolate(coarse, size=(height, width), mode="bilinear", align_corners=False)

    @pytest.mark.parametrize("height, width", [(64, 96), (37, 53), (1, 1), (108, 192)])
    def test_output_is_one_logit_map_of_the_input_size(self, model, height, width):
        logits = model.eval()(self.batch(height=height, width=width))
        assert logits.shape == (2, 1, height, width)
        assert logits.dtype == torch.float32 and torch.isfinite(logits).all()

    def test_backward_reaches_every_parameter(self, model):
        x = self.batch()
        target = (x[:, :1] > 0.5).float()
        F.binary_cross_entropy_with_logits(model.train()(x), target).backward()
        for name, parameter in model.named_parameters():
            assert parameter.grad is not None, f"{name} gets no gradient"
            assert torch.isfinite(parameter.grad).all(), f"{name} has a non-finite gradient"
        cancelled = biases_cancelled_by_batchnorm(model)
        still = [name for name, p in model.named_parameters() if not p.grad.abs().sum() > 0 and name not in cancelled]
        assert not still, f"all-zero gradient: {still}"

    def test_a_few_steps_fit_one_batch(self, model):
        # The model can learn: a mask that is a threshold of the input is fitted within a few steps.
        x = self.batch(height=64, width=64)
        target = (x[:, :1] > 0.5).float()
        optimizer = torch.optim.AdamW(model.parameters(), lr=self.fit_learning_rate)
        model.train()
        for _ in range(self.fit_steps):
            optimizer.zero_grad()
            F.binary_cross_entropy_with_logits(model(x), target).backward()
            optimizer.step()
        with torch.no_grad():
            accuracy = ((model(x) > 0) == (target > 0)).float().mean().item()
        assert accuracy > 0.9, f"pixel accuracy after {self.fit_steps} steps: {accuracy:.3f}"

    def test_eval_mode_is_deterministic_and_batch_independent(self, model):
        model.eval()
        x = self.batch(batch=3)
        with torch.no_grad():
            first, second = model(x), model(x)
            alone = model(x[1:2])
        assert torch.equal(first, second)
        torch.testing.assert_close(alone, first[1:2], atol=1e-5, rtol=1e-4)

    def test_torch_export_matches_eager(self, model):
        model.eval()
        x = self.batch(batch=1, height=64, width=64)
        exported = torch.export.export(model, (x,))
        other = self.batch(batch=1, height=64, width=64, seed=2)
        with torch.no_grad():
            torch.testing.assert_close(exported.module()(other), model(other), atol=1e-5, rtol=1e-4)

    def test_wrong_channel_count_says_what_to_do(self, model):
        with pytest.raises(ValueError, match=f"{self.in_channels}"):
            model(torch.zeros(1, self.in_channels + 1, 32, 32))


def biases_cancelled_by_batchnorm(model: nn.Module) -> set[str]:
    """Convolution biases that a BatchNorm right after them cancels (smp's ConvBnRelu runs conv, then bn).

    Their gradient is zero in exact arithmetic, so whether it comes out 0 or 1e-9 is rounding: the check for a
    non-zero gradient would pass or fail by chance on them.
    """
    names = set()
    for name, module in model.named_modules():
        conv, norm = getattr(module, "conv", None), getattr(module, "bn", None)
        if isinstance(conv, nn.Conv2d) and conv.bias is not None and isinstance(norm, nn.BatchNorm2d):
            names.add(f"{name}.conv.bias")
    return names
