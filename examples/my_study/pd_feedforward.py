"""A comparator of the user's (docs/extending.md, step 2): PD with the reference's
feedforward and no model, u = y_m^(r) + K_Cᵀ(x_d − x̂).

On a plant with F = 0 and G = I it makes the error dynamics exactly those of K_C (13),
ê^(r) + K_Cᵀê = 0; elsewhere F and G − I are left to the PD part.
"""
from it2exp.control.plugins import ControllerPlugin
from it2exp.plugin import kernel_function


@kernel_function
def pd_feedforward_law(c, X, x_d, y_m_r, hold, u_hold, ws, u, dX):
    """u = y_m^(r) + K_Cᵀ(x_d − x̂) in every lane; the observer a linear differentiator."""
    L = X.shape[1]
    for i in range(c.m):
        for l in range(L):
            u[i, l] = y_m_r[i]
            ws.applied[i, l] = 0.0
        for a in range(c.n):
            for l in range(L):
                u[i, l] += c.K_C[a, i] * (x_d[a] - X[c.n + a, l])
    if hold:
        for i in range(c.m):
            for l in range(L):
                u[i, l] = u_hold[i, l]


class PDFeedforward(ControllerPlugin):
    """PD plus the reference's feedforward y_m^(r); reads K_C, no model, no adaptive state."""

    law = staticmethod(pd_feedforward_law)
    reads_K_C = True
