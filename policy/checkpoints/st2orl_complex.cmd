# trained (update 20000, validation success 0.94):
.venv/bin/st2orl train --dataset data/complex.h5 --eval-every 5000 --algo st2orl --out runs/st2orl_complex_b100 --updates 20000 --force
# evaluated on test cases 0-499:
st2orl evaluate --policy st2orl --scenario complex --episodes 500 --json policy/checkpoints/st2orl_complex.eval.json
# then extended (validation 0.93 at 25000, below the 20000 checkpoint, which stays):
.venv/bin/st2orl train --dataset data/complex.h5 --eval-every 5000 --algo st2orl --out runs/st2orl_complex_b100 --updates 25000 --resume
