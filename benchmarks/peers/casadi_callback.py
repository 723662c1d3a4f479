"""The Jacobian function CasADi asks a one-input, one-output `casadi.Callback` for, shared
by the peer's eigensolve (`casadi_beam`) and the IPOPT driver's csid_jax objective."""

from __future__ import annotations

import casadi as ca


class JacobianCallback(ca.Callback):
    """The Jacobian of a one-input, one-output `Callback`: inputs (the input, the unused
    nominal output), one output; subclasses give `get_sparsity_in/out` and `eval`."""

    def __init__(self, name, inames, onames, opts):
        ca.Callback.__init__(self)
        self._inames, self._onames = inames, onames
        self.construct(name, opts)

    def get_n_in(self):
        return 2

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return self._inames[i]

    def get_name_out(self, i):
        return self._onames[i]
