# its dataset (sha256 87f3557d6c5f...):
st2orl collect --scenario complex --transitions 500000 --seed 0 --out data/complex.h5
# trained (update 25000, validation success 0.960, 1 torch thread):
st2orl train --algo st2orl --dataset data/complex.h5 --out runs/mirror/st2orl_tau07_mirror_complex_s2 --seed 2 --updates 30000 --threads 1 --tau 0.7 --augment mirror
# evaluated on test cases 0-499:
st2orl evaluate --policy st2orl --scenario complex --episodes 500 --json policy/checkpoints/st2orl_complex.eval.json
