#!/bin/bash
# SLURM job array rendered by tribo: array task i runs {{ description }},
# as `<command> --task i`, on the storage shared with the submitting host.
#SBATCH --job-name={{ job_name }}
#SBATCH --array={{ array }}
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=1
#SBATCH --mem={{ mem_mb }}M
#SBATCH --output={{ log_dir }}/task-%A_%a.out
{% if partition %}#SBATCH --partition={{ partition }}
{% endif %}{% if account %}#SBATCH --account={{ account }}
{% endif %}{% if time %}#SBATCH --time={{ time }}
{% endif %}
set -u
{% if setup %}{{ setup }}
{% endif %}cd {{ workdir }}
exec {{ command }} --task "$SLURM_ARRAY_TASK_ID"
