# its dataset (sha256 d3f29b04e7b9...):
st2orl collect --scenario complex --transitions 500000 --seed 0 --perception laser --out data/complex_laser.h5
# trained (update 15000, validation success 0.814, 1 torch thread):
st2orl train --dataset data/complex_laser.h5 --out runs/laser/bc_laser_mixed_complex_s0 --threads 1 --perceived --also-true --algo bc --seed 0 --updates 20000
# evaluated on test cases 0-499:
st2orl evaluate --policy bc_laser --scenario complex --episodes 500 --json policy/checkpoints/bc_laser_complex.eval.json
st2orl evaluate --policy bc_laser --scenario complex --episodes 500 --perception laser --json policy/checkpoints/bc_laser_complex.sensor.eval.json
