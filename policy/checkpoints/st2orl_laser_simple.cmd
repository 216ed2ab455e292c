# its dataset (sha256 1d536bc67a01...):
st2orl collect --scenario simple --transitions 500000 --seed 0 --perception laser --out data/simple_laser.h5
# trained (update 10000, validation success 0.678, 1 torch thread):
st2orl train --dataset data/simple_laser.h5 --out runs/laser/st2orl_laser_mixed_simple_s0 --threads 1 --perceived --also-true --algo st2orl --tau 0.7 --seed 0 --updates 15000
# evaluated on test cases 0-499:
st2orl evaluate --policy st2orl_laser --scenario simple --episodes 500 --json policy/checkpoints/st2orl_laser_simple.eval.json
st2orl evaluate --policy st2orl_laser --scenario simple --episodes 500 --perception laser --json policy/checkpoints/st2orl_laser_simple.sensor.eval.json
