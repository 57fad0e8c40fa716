"""Controllers: reference impedance model, RBF neural-network adaptive control, fuzzy inference,
variable impedance, and the shared RBF basis (above ``human`` and ``robot``)."""
