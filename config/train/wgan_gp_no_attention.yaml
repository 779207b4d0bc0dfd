# Ablation: the default model without self-attention in the generator and the critic.
# motion-synth train config/train/wgan_gp_no_attention.yaml
data: ../data/pybullet.yaml
model:
  kind: gan
  generator: {attention: false}
  critic: {attention: false}
