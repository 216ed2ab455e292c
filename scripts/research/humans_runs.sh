#!/bin/bash
# every shipped policy x {orca, orca visible, sfm, sfm visible} x both scenarios, test cases 0-499; skips done cells
cd "$(dirname "$0")/../.."
export OMP_NUM_THREADS=1
out=results/human_models
for P in orca st2orl iql bc cadrl lstm_rl sarl dsrnn st2orl_lds iql_lds bc_lds bc_laser st2orl_laser; do
  for S in simple complex; do
    for M in orca sfm; do
      for V in "" _visible; do
        j=$out/${P}_${S}_${M}${V}.json
        if [ -f "$j" ] && python -c "import json,sys; sys.exit(json.load(open('$j'))['episodes']!=500)" 2>/dev/null; then continue; fi
        flag=""; [ -n "$V" ] && flag=--robot-visible
        t0=$(date +%s)
        .venv/bin/st2orl evaluate --policy $P --scenario $S --human-model $M $flag --episodes 500 --json $j
        echo "$P $S $M$V $(( $(date +%s) - t0 )) s" >> $out/times.txt
      done
    done
  done
done
echo done >> $out/times.txt
