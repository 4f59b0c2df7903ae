// `leman batch`: many shots from one manifest, each an ordinary `leman bake` into DIR/<shot>/, run
// here a few at once or submitted to Slurm as a job array; `leman batch status` reports on them
// and `leman batch task` is what each array task runs. docs/batch.md describes it all.
#include <filesystem>
#include <iostream>
#include <thread>

#include "app/args.h"
#include "app/batch/batch_folder.h"
#include "app/batch/local_run.h"
#include "app/batch/manifest.h"
#include "app/batch/process.h"
#include "app/batch/shot_scene.h"
#include "app/batch/shot_task.h"
#include "app/batch/slurm.h"
#include "app/batch/status.h"
#include "app/subcommands.h"
#include "core/files.h"

namespace leman::app {
namespace {

const char* kHelp =
    "leman batch MANIFEST --out DIR [--local J | --slurm [--partition P] [--time T] [--cpus N]\n"
    "            [--mem M] [--throttle K]] [--check]\n"
    "leman batch status DIR [--json] [--no-scheduler]\n"
    "leman batch task DIR --index I [--threads N]\n"
    "  Bakes every shot of MANIFEST (JSON, docs/batch.md) into DIR/<shot>/: its scene with its\n"
    "  motion (a BVH retargeted by a map, or the scene's own keys), frame range, fps, substeps "
    "and\n"
    "  refine, baked by `leman bake`, with the shot's log, scene.json, frames, bake.json and\n"
    "  status.json. The whole manifest is checked first; a broken shot stops everything before it\n"
    "  starts. A shot that fails while it runs does not stop the others.\n"
    "  --local J     run J shots at once on this machine (default 1), a progress line per shot;\n"
    "                exit code 1 when a shot failed.\n"
    "  --slurm       write DIR/batch.sbatch (an array job, one task per shot) and submit it with\n"
    "                sbatch; prints the job id. DIR and the leman binary must be on storage every\n"
    "                node sees. --partition, --time (Slurm's formats), --cpus (per task, also the\n"
    "                bake's threads; default 1), --mem (per task, e.g. 4G), --throttle (tasks at\n"
    "                once) override the manifest's \"slurm\" object.\n"
    "  --check       check the manifest, print its shots, write nothing.\n"
    "  A task stopped by SIGTERM (requeue, preemption) stops after its frame and resumes from it\n"
    "  when it runs again; running a batch again into the same DIR keeps the shots already done\n"
    "  with the same settings and resumes the interrupted ones. Ctrl-C on --local stops every\n"
    "  shot after its frame, prints the command that resumes and exits with status 130 (143\n"
    "  after SIGTERM); an interrupted task (batch task) exits with status 3.\n"
    "  status: per shot queued / running / done / failed / interrupted, frames done, time, the\n"
    "  bake's max_penetration and joint checks; from the files in DIR, and from squeue / sacct\n"
    "  when they are on PATH (not with --no-scheduler). --json for machines.\n"
    "  task: runs shot I of DIR (what each array task runs).\n";

int batch_status_command(int argc, char** argv) {
  const Args a = parse(argc, argv, 3, {}, {"help", "json", "no-scheduler"});
  if (a.has("help")) {
    std::cout << kHelp;
    return 0;
  }
  if (a.pos.size() != 1) throw Usage("batch status takes exactly one batch folder");
  const BatchStatus st = batch_status(a.pos[0], !a.has("no-scheduler"));
  std::cout << (a.has("json") ? status_json(st) : status_table(st));
  return 0;
}

int batch_task_command(int argc, char** argv) {
  const Args a = parse(argc, argv, 3, {"index", "threads"}, {"help"});
  if (a.has("help")) {
    std::cout << kHelp;
    return 0;
  }
  if (a.pos.size() != 1) throw Usage("batch task takes exactly one batch folder");
  const int index = parse_int(a.get("index"), "--index", 0, 1000000);
  const int threads = a.has("threads") ? parse_int(a.get("threads"), "--threads", 0, 4096) : 0;
  catch_stop_signals();
  return run_shot_task(a.pos[0], index, threads);
}

// The manifest's Slurm options with the command line's on top.
SlurmOptions slurm_options(const Manifest& m, const Args& a) {
  SlurmOptions o = m.slurm;
  auto text = [&](const char* flag, SlurmValue kind, std::string& out) {
    if (!a.has(flag)) return;
    out = a.get(flag);
    if (!valid_slurm_value(kind, out))
      throw Usage(std::string("--") + flag + ": expected " + slurm_value_expected(kind));
  };
  text("partition", SlurmValue::partition, o.partition);
  text("time", SlurmValue::time, o.time);
  text("mem", SlurmValue::memory, o.mem_per_task);
  if (a.has("cpus")) o.cpus_per_task = parse_int(a.get("cpus"), "--cpus", 1, 4096);
  if (a.has("throttle")) o.throttle = parse_int(a.get("throttle"), "--throttle", 1, 1000000);
  return o;
}

std::string job_name(const std::string& manifest) {
  std::string stem = manifest.substr(
      manifest.find_last_of('/') == std::string::npos ? 0 : manifest.find_last_of('/') + 1);
  if (stem.size() > 5 && stem.substr(stem.size() - 5) == ".json") stem.resize(stem.size() - 5);
  std::string out = "leman-";
  for (unsigned char c : stem)
    out += std::isalnum(c) || c == '_' || c == '-' || c == '.' ? char(c) : '_';
  return out.substr(0, 64);
}

}  // namespace

int cmd_batch(int argc, char** argv) {
  if (argc >= 3 && std::string(argv[2]) == "status") return batch_status_command(argc, argv);
  if (argc >= 3 && std::string(argv[2]) == "task") return batch_task_command(argc, argv);
  const Args a =
      parse(argc, argv, 2, {"out", "local", "partition", "time", "cpus", "mem", "throttle"},
            {"help", "slurm", "check"});
  if (a.has("help")) {
    std::cout << kHelp;
    return 0;
  }
  if (a.pos.size() != 1)
    throw Usage("batch takes exactly one MANIFEST (or: batch status DIR, batch task DIR)");
  const bool slurm = a.has("slurm");
  if (slurm && a.has("local")) throw Usage("give --local or --slurm, not both");
  if (!slurm)
    for (const char* k : {"partition", "time", "cpus", "mem", "throttle"})
      if (a.has(k)) throw Usage(std::string("--") + k + " is for --slurm");
  const int jobs = a.has("local") ? parse_int(a.get("local"), "--local", 1, 1024) : 1;
  const std::string manifest_path = absolute_path(a.pos[0]);
  Manifest manifest = read_manifest(manifest_path);
  const SlurmOptions options = slurm_options(manifest, a);
  manifest.slurm = options;
  // Every shot checked before anything is written or submitted.
  const std::vector<ShotTiming> timing = check_shots(manifest);
  if (a.has("check")) {
    for (size_t i = 0; i < manifest.shots.size(); ++i)
      std::printf("%-24s %6d frames at %g fps  %s\n", manifest.shots[i].name.c_str(),
                  timing[i].frames, timing[i].fps, manifest.shots[i].scene.c_str());
    std::printf("%s: %zu shots, all valid\n", manifest_path.c_str(), manifest.shots.size());
    return 0;
  }
  if (slurm)
    check(on_path("sbatch"), "batch --slurm: sbatch is not on PATH (is this a Slurm submit host?)");
  BatchRecord batch;
  batch.dir = absolute_path(a.get("out"));
  batch.manifest = manifest_path;
  batch.leman = self_path();
  batch.mode = slurm ? "slurm" : "local";
  batch.created = unix_now();
  for (size_t i = 0; i < manifest.shots.size(); ++i)
    batch.shots.push_back(
        {manifest.shots[i].name, timing[i].frames, timing[i].fps, shot_spec(manifest.shots[i])});
  std::string script;
  if (slurm) script = sbatch_script(batch, options, job_name(manifest_path));  // checks the paths
  std::filesystem::create_directories(batch.dir);
  write_batch(batch, manifest);
  if (slurm) {
    std::filesystem::create_directories(join_path(batch.dir, "slurm"));
    const std::string script_path = join_path(batch.dir, "batch.sbatch");
    write_file_atomic(script_path, script);
    batch.job_id = submit_sbatch(script_path);
    write_batch(batch, manifest);
    std::fprintf(stderr, "submitted %zu shots as Slurm array job %s (leman batch status %s)\n",
                 batch.shots.size(), batch.job_id.c_str(), batch.dir.c_str());
    std::printf("%s\n", batch.job_id.c_str());
    return 0;
  }
  catch_stop_signals();
  const int hw = int(std::max(1u, std::thread::hardware_concurrency()));
  const int threads = std::max(1, hw / jobs);
  std::fprintf(stderr, "batch: %zu shots, %d at once (%d thread%s each), into %s\n",
               batch.shots.size(), jobs, threads, threads == 1 ? "" : "s", batch.dir.c_str());
  const double t0 = unix_now();
  const int not_done = run_local(batch, jobs, threads);
  std::fprintf(stderr, "batch: %zu of %zu shots done in %.1f s%s\n",
               batch.shots.size() - size_t(not_done), batch.shots.size(), unix_now() - t0,
               not_done ? " (see leman batch status)" : "");
  // Stopped: the shots ran stop after their frame and resume when the same batch runs again.
  if (stop_requested() && not_done)
    throw Stopped{"stopped by " + signal_name(stop_signal()) + " with " + std::to_string(not_done) +
                  " of " + std::to_string(batch.shots.size()) + " shots not done; resume with: " +
                  shell_words(std::vector<std::string>(argv, argv + argc))};
  return not_done ? 1 : 0;
}

}  // namespace leman::app
