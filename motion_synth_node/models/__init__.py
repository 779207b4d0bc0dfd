"""Networks of the Attention WGAN-GP (generator, critic, classifier), LSTM and siMLPe (ROS-free).

Every network maps motion in the canonical, normalised frame: (B, T, J, 3)
tensors, canonicalised on the last seed frame and normalised with the
dataset's Normalizer.
"""
from motion_synth_node.models.attention import SelfAttention
from motion_synth_node.models.classifier import Classifier, ClassifierConfig
from motion_synth_node.models.critic import Critic, CriticConfig
from motion_synth_node.models.generator import Generator, GeneratorConfig
from motion_synth_node.models.lstm import LSTMConfig, LSTMForecaster
from motion_synth_node.models.simlpe import SiMLPe, SiMLPeConfig

__all__ = ['SelfAttention', 'Generator', 'GeneratorConfig', 'Critic', 'CriticConfig', 'Classifier',
           'ClassifierConfig', 'LSTMForecaster', 'LSTMConfig', 'SiMLPe', 'SiMLPeConfig']
