# dcomm --help: what dcomm is, its config groups and presets. The groups table comes from
# dcomm.config.groups_help (conf/ and plugins' options, no *_schema entries, which Hydra's
# $APP_CONFIG_GROUPS would list); "selected" is the option this command line selects (None: none).
app_name: dcomm
header: |
  dcomm: learning discrete, bandwidth-limited communication by backpropagation.
  Graph nodes (a GAT on Cora) or two robots on a grid (A2C) send each other messages through a
  digital channel: integers on the wire, counted in bits. Every run reports accuracy against bits.
footer: |
  Print the composed config: dcomm --cfg job [overrides]. Hydra's own flags: dcomm --hydra-help.
template: |
  ${hydra.help.header}
  Usage:
    dcomm [group=option ...] [key=value ...]     one run, e.g. dcomm channel.levels=8 seed=1
    dcomm -m key=a,b seed=0,1 [...]              a sweep: one job per combination
    dcomm experiment=<preset> [...]              a sweep preset (below); relaunching resumes it
  From the repository:
    make run     install into .venv if needed, then train the default (GAT on Cora, discrete M=16)
    make test    install into .venv if needed, then run the test suite

  == Config groups: group=option ==
  ${dcomm_groups:}
  Any key of a group can be overridden too (channel.levels=4, train.epochs=300, env.size=5).
  task=gridnav selects env gridnav, model ffcomm, train a2c; task=vmas env vmas, model mlpcomm, train a2c;
  bernoulli is for RL only.

  == Presets: experiment=<preset>, into outputs/sweeps/<preset>/ ==
    cora_levels     real (8 features per head), M in 16, 8, 4, 2, M=2 on a wider GAT; 5 seeds
    cora_penalty    M in 16, 8 x 12 penalty weights lambda, real with 8 and 1 features per head,
                    M=16 with 4 and 2 features per head; 5 seeds
    cora_wire       real, arm=wire_distill (wire_best distilled, rate 0.35; and at 0.25), arm=wire_best; 20 seeds
    cora_screen     distillation weights, temperatures and rates for wire_distill, on seeds 10-12
    cora_optuna     Optuna search over lambda (log scale) and M: val accuracy vs bits per edge
    graph_citeseer  GAT, GCN, SAGE x real, M=16, M=4, M=16 with the penalty, M=4 rate-coded; CiteSeer,
                    random splits of 1,500 test nodes; 10 seeds
    graph_synthetic the same arms on a synthetic graph of 140k edges, 5,000 test nodes; 10 seeds
    grid_channels   grid: real, discrete M=16, RCL 40 bits, Gumbel M=16, no messages; 3 seeds
    grid_capacity   grid: real and M in 16, 8, 4, 2 at 10 elements, M=2 at 5 and 2 elements; 3 seeds
    grid_wire       grid: arm=grid_wire (goal-only, undithered messages, sent on change); 5 seeds
    vmas_channels   VMAS simple_reference and simple_speaker_listener: real, M=16, fair RCL 40 bits,
                    Gumbel M=16, no messages; 3 seeds
    vmas_team       VMAS team_reference at N = 2, 4, 8, 16: real, M=16, no messages on the ring, M=16 all
                    heard through attention pooling; 3 seeds
  A preset's arms and params are keys: dcomm experiment=cora_levels --cfg hydra -p hydra.sweeper
  Fewer seeds: dcomm experiment=cora_levels 'hydra.sweeper.params.seed="range(2)"'

  ${hydra.help.footer}
