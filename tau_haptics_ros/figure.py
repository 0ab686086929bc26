"""Figures: the paper's Figure 3 (deviation and torque per joint), the trade-off, the grid."""

import numpy as np

__all__ = ['plot_figure3', 'plot_tradeoff', 'plot_grid']

LABELS = {'lqr': 'MIMO (LQR)', 'pid': 'SISO (6 PIDs)'}
COLORS = {'lqr': 'tab:blue', 'pid': 'tab:orange'}


def plot_figure3(records, path, title=None):
    """Write the figure as a PNG: one row per joint, deviation (left) and torque (right).

    Parameters
    ----------
    records : dict
        Controller kind -> record (``t``, ``q``, ``tau``, ``setpoint``, ``joint_names``).
    path : path
        PNG to write.
    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    names = next(iter(records.values()))['joint_names']
    fig, axes = plt.subplots(len(names), 2, figsize=(11, 2.0 * max(len(names), 2)),
                             sharex=True, squeeze=False)
    for kind, rec in records.items():
        dev = (rec['q'] - rec['setpoint']) * 1e5
        for i in range(len(names)):
            axes[i, 0].plot(rec['t'], dev[:, i], color=COLORS.get(kind), label=LABELS.get(kind))
            axes[i, 1].plot(rec['t'], rec['tau'][:, i], color=COLORS.get(kind),
                            label=LABELS.get(kind))
    for i, name in enumerate(names):
        axes[i, 0].set_ylabel(f'joint {i + 1}\n{name}\n(1e-5 rad)', fontsize=8)
        axes[i, 1].set_ylabel('torque (N m)', fontsize=8)
        for ax in axes[i]:
            ax.grid(True, alpha=0.3)
            ax.tick_params(labelsize=8)
    axes[0, 0].set_title('joint position deviation')
    axes[0, 1].set_title('control input torque')
    axes[0, 1].legend(fontsize=8, loc='upper right')
    for ax in axes[-1]:
        ax.set_xlabel('time (s)')
    fig.suptitle(title or 'Joint deviation and torque under a 5 N push at the TCP '
                 '(0.05 s to 0.30 s)', fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_tradeoff(report, path):
    """Write the robustness trade-off as a PNG: stiffness and rest noise against delay.

    Parameters
    ----------
    report : dict
        :func:`~tau_haptics_ros.studies.robustness.robustness_report`'s.
    path : path
        PNG to write.
    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, (ax_k, ax_n, ax_r) = plt.subplots(1, 3, figsize=(13, 3.6))
    for kind, entry in report['controllers'].items():
        cases = sorted((c for c in entry['cases'] if c['encoder_scale'] == 1),
                       key=lambda c: c['delay_samples'])
        d = [c['delay_samples'] for c in cases]
        stable = [c['stable'] for c in cases]
        stiff = [c['stiffness_n_per_mm'] if s else float('nan') for c, s in zip(cases, stable)]
        noise = [c['rest_torque_rms_nm'] if s else float('nan') for c, s in zip(cases, stable)]
        style = dict(color=COLORS.get(kind), marker='o', label=LABELS.get(kind))
        ax_k.plot(d, stiff, **style)
        ax_n.plot(d, noise, **style)
        ax_r.plot(d, [c['spectral_radius'] for c in cases], **style)
    ax_k.set_ylabel('stiffness along z (N/mm)')
    ax_n.set_ylabel('torque noise at rest, RMS (N m)')
    ax_r.set_ylabel('spectral radius, linear sampled loop')
    ax_r.axhline(1.0, color='k', lw=0.8)
    for ax in (ax_k, ax_n, ax_r):
        ax.set_xlabel('delay (control periods of 1 ms)')
        ax.grid(True, alpha=0.3)
    ax_k.legend(fontsize=8)
    fig.suptitle('Realistic device, nominal encoder, 5 N push along z: designs for 1 period '
                 'of delay run at 0-5 (unstable cases left out of the first two)', fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_grid(report, path, levels=3):
    """Write the workspace study as a PNG: per controller, the worst Table II ratio per pose.

    Parameters
    ----------
    report : dict
        :func:`~tau_haptics_ros.studies.grid.run_grid`'s, on the mechanism's grid (poses in
        its order: position levels x, y, z outer, angle levels inner).
    path : path
        PNG to write. Rows are the ``levels**3`` positions, columns the ``levels**3``
        orientations; the colour is a case's largest value / limit over Table II's checks
        (1 is the limit), a cross marks a failed case.
    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    kinds = list(report['cases'])
    side = levels ** 3
    fig, axes = plt.subplots(1, len(kinds), figsize=(5.5 * len(kinds), 5.2), squeeze=False)
    image = None
    for ax, kind in zip(axes[0], kinds):
        cases = report['cases'][kind]
        ratio = np.array([max(c['ratios'].values()) if c['ratios'] else np.nan for c in cases])
        failed = np.array([not c['meets_table_ii'] for c in cases])
        grid = ratio.reshape(side, side)
        image = ax.imshow(grid, norm=LogNorm(vmin=0.05, vmax=5.0), cmap='RdYlGn_r',
                          origin='lower')
        rows, cols = np.nonzero(failed.reshape(side, side))
        ax.plot(cols, rows, 'kx', markersize=4)
        summary = report['controllers'][kind]
        ax.set_title(f"{kind.upper()}: Table II met at {summary['meets']} of {len(cases)} "
                     f"poses", fontsize=9)
        ax.set_xlabel(f'orientation index ({levels}^3: alpha, beta, gamma levels)', fontsize=8)
        ax.set_ylabel(f'position index ({levels}^3: x, y, z levels)', fontsize=8)
        ax.tick_params(labelsize=7)
    fig.colorbar(image, ax=axes[0].tolist(), shrink=0.8,
                 label='largest value / Table II limit (x: not met)')
    fig.suptitle(f"The wall over the workspace ({report['sensing']} device, LQR model: "
                 f"{report['policy']})", fontsize=10)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
