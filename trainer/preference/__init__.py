"""R_H, D, R_D, the query sampler and the policy archive Pi.

No re-exports: importing a light module of this package (the seed commands, say) must not import torch.
"""
