"""An independent, scalar transcription of the closed-loop equations (DESIGN §2).

Written from the equations, not from ``bluerov_cli.dynamics``, so that comparing the two checks the
physics as well as the integrator. Used with ``scipy.integrate.solve_ivp`` at tight tolerance.
"""

import math


def reference_rhs(t, s, *, M, d_lin, d_quad, w_f, limits, gains, setpoint, current,
                  noise=(0, 0, 0)):
    x, y, psi, u, v, r = s[0:6]
    zi = s[6:9]
    zd = s[9:12]
    tf = s[12:15]
    cx, cy = current
    c, sn = math.cos(psi), math.sin(psi)
    # body-frame current u_c = U cos(beta - psi), v_c = U sin(beta - psi)
    speed, beta = math.hypot(cx, cy), math.atan2(cy, cx)
    uc, vc = speed * math.cos(beta - psi), speed * math.sin(beta - psi)
    nur = (u - uc, v - vc, r)
    drag = [-(d_lin[i] + d_quad[i] * abs(nur[i])) * nur[i] for i in range(3)]
    tau = [min(max(tf[i], -limits[i]), limits[i]) for i in range(3)]
    dnu = [(tau[i] + drag[i]) / M[i] for i in range(3)]
    meas = (x + noise[0], y + noise[1], psi + noise[2])
    e = [setpoint[i] - meas[i] for i in range(3)]
    e[2] = math.atan2(math.sin(e[2]), math.cos(e[2]))
    out_pid, dzd = [], []
    for i in range(3):
        kp, ki, kd, n = gains[i]
        dzd.append(n * (kd * e[i] - zd[i]))
        out_pid.append(kp * e[i] + ki * zi[i] + dzd[i])
    ux, uy, upsi = out_pid
    cmd = (c * ux + sn * uy, -sn * ux + c * uy, upsi)
    dtf = [w_f * (cmd[i] - tf[i]) for i in range(3)]
    return [u * c - v * sn, u * sn + v * c, r, *dnu, *e, *dzd, *dtf]
