"""Figure 3 of the paper: joint deviation and torque per joint, both controllers."""

__all__ = ['plot_figure3']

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
    fig, axes = plt.subplots(len(names), 2, figsize=(11, 2.0 * len(names)), sharex=True)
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
