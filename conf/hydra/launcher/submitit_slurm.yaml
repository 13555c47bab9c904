# Sweeps on a Slurm cluster through submitit (hydra-submitit-launcher 1.2): one Slurm job per sweep job,
# submitted as one job array from the login node, which waits for them and then writes sweep.json.
#
#   herdctl train -m hydra/launcher=submitit_slurm hydra.launcher.partition=cpu seed=0,1,2,3
#
# This file replaces the plugin's own submitit_slurm config, so it lists every key the plugin reads; the
# four you will usually set come first. The sweep folder (runs/sweeps/...) must be on a filesystem that the
# compute nodes share with the login node: the jobs write their run folders and outcomes there.
_target_: hydra_plugins.hydra_submitit_launcher.submitit_launcher.SlurmLauncher

partition: null        # sbatch --partition: the queue to run in (null: the cluster's default partition)
timeout_min: 240       # [min] sbatch --time: each job's wall-clock limit; the smoke experiment needs ~1 min
cpus_per_task: ${algo.torch_threads} # sbatch --cpus-per-task: a job steps its worlds in one process and
                                     # trains with algo.torch_threads torch threads
mem_gb: 8              # [GB] sbatch --mem: memory per job (a 64-world run stays well under 2 GB)

# -- further sbatch options (null: not passed) -----------------------------------------------------------
account: null          # --account: the allocation to charge
qos: null              # --qos: quality of service
constraint: null       # --constraint: node features, e.g. "skylake"
exclude: null          # --exclude: nodes to avoid
comment: null          # --comment
gres: null             # --gres: generic resources; herdctl trains on the CPU, so none are needed
gpus_per_node: null    # herdctl trains on the CPU
gpus_per_task: null
cpus_per_gpu: null
mem_per_gpu: null
mem_per_cpu: null      # --mem-per-cpu: use instead of mem_gb, not with it
nodes: 1               # one node per job: a run does not span nodes
tasks_per_node: 1      # one task per job: one run folder per task
additional_parameters: {} # any other sbatch option, e.g. {mail-user: me@example.org, mail-type: END}
setup: null            # shell lines run before the job, e.g. ["source /path/to/herdctl/.venv/bin/activate"]

# -- submitit's own settings ------------------------------------------------------------------------------
submitit_folder: ${hydra.sweep.dir}/.submitit/%j # submitit's pickles and each job's stdout and stderr
name: ${hydra.job.name}   # the Slurm job name
stderr_to_stdout: false
array_parallelism: 256    # at most this many jobs of the array run at once
signal_delay_s: 120       # [s] USR1 this long before the time limit
max_num_timeout: 0        # no automatic resubmission on timeout: continue such a run with
                          # herdctl train resume=<run folder>, which picks up its newest checkpoint
