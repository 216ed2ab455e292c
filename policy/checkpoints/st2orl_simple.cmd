# its dataset (sha256 4e4ed211d357...):
st2orl collect --scenario simple --transitions 500000 --seed 0 --out data/simple.h5
# trained (update 15000, validation success 0.990, 1 torch thread):
st2orl train --algo st2orl --dataset data/simple.h5 --out runs/mirror/st2orl_tau07_mirror_simple_s2 --seed 2 --updates 15000 --threads 1 --tau 0.7 --augment mirror
# evaluated on test cases 0-499:
st2orl evaluate --policy st2orl --scenario simple --episodes 500 --json policy/checkpoints/st2orl_simple.eval.json
