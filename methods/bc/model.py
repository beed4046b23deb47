"""BC model: the shared encoder-policy with only the action loss."""

from gabril_bench.method import Batch, EncoderPolicy, LossOutput


class BC(EncoderPolicy):
    def loss(self, batch: Batch) -> LossOutput:
        loss = self.action_loss(self(batch.obs), batch.actions)
        return LossOutput(loss, {"bc": float(loss.detach())})
