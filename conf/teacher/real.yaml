# Distillation (graph task): the student also learns a trained teacher's soft predictions on every node,
#   loss = task loss + weight * T^2 * KL(teacher_T || student_T)  (+ the penalty and rate terms).
# A teacher is the run `dcomm <overrides> seed=S` on the student's task and data (S: the student's seed,
# then S+1000, ... for an ensemble); it trains once, and its predictions are cached under data.root/teachers.
# Run: dcomm arm=wire_best teacher=real teacher.weight=0.5
defaults:
  - real_schema
  - _self_
name: real
weight: 1.0             # >= 0; the distillation term's weight (0: the teacher is not used)
temperature: 2.0        # > 0; softmax temperature of both teacher and student in the term
ensemble: 1             # teachers, their probabilities averaged
overrides: [channel=real]   # what makes the teacher (on top of the defaults): the real channel's GAT
