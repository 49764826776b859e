"""The DAPPER loop, the compared methods, sweeps and reports.

No re-exports: importing a light module of this package (its config, say) must not import torch.
"""
