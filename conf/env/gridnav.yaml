# Two robots on a size x size grid, each must reach its own goal but only sees its own location
# and the OTHER robot's goal. Starts and goals are drawn uniformly per robot at every reset.
# Actions per robot: 0 stay, 1 up, 2 down, 3 left, 4 right (walls block; robots may share a cell).
defaults:
  - gridnav_schema
  - _self_
name: gridnav
size: 10                # grid side G (>= 2); observations are (2, G, G) one-hot planes per robot
agents: 2               # robots; only 2 are supported
max_steps: 50           # episode truncated after this many steps
num_envs: 64            # parallel episodes batched inside one env (batch_size [num_envs])
# Reward of each robot per step; the team reward (sum over robots) goes to both agents:
#   w_progress * (decrease of its Manhattan distance to its goal)
#   - w_step if it is not at its goal after the move
#   - w_stay if it chose stay while not at its goal
w_progress: 1.0
w_step: 0.1
w_stay: 0.1
