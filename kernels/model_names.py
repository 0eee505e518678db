"""The names of the contact models, of the elasto-plastic NFD's unloading laws and of the VQZ TFD's
histories, importable without
Taichi (the CLI's choices, the scene schema, the kernels' compile-time switches), from the law
registry (epdem.kernels.laws)."""
from .laws import PRESETS, law

MODEL_NAMES = tuple(PRESETS)

#: the unloading laws of the elasto-plastic NFD (docs/contact-models.md, "NFD unloading") and the one
#: used where a scene names none
NORMAL_UNLOADING_LAWS = law("normal", "vqz").variants
DEFAULT_NORMAL_UNLOADING = NORMAL_UNLOADING_LAWS[0]

#: how the VQZ TFD carries its history (docs/contact-models.md, "Tangential history") and the default
TANGENTIAL_HISTORIES = law("tangential", "vqz").variants
DEFAULT_TANGENTIAL_HISTORY = TANGENTIAL_HISTORIES[0]
