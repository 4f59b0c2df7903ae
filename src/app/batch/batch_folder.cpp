#include "app/batch/batch_folder.h"

#include <sys/stat.h>

#include <chrono>
#include <cstdio>

#include "core/error.h"
#include "core/files.h"
#include "document/json_node.h"

namespace leman::app {
namespace {

bool exists(const std::string& path) {
  struct stat st {};
  return ::stat(path.c_str(), &st) == 0;
}

model::json read_json(const std::string& path) { return model::parse_json(read_file(path), path); }

}  // namespace

std::string shot_folder(const std::string& dir, const std::string& name) {
  return join_path(dir, name);
}

std::string shot_spec(const Shot& shot) {
  // The settings and the files they name: an edited scene, skin or BVH is a new shot.
  std::string all = shot_to_json(shot).dump();
  auto add_file = [&](const std::string& path) {
    try {
      all += "\n" + path + " " + content_digest(read_file(path));
    } catch (const Error&) {
      all += "\n" + path + " missing";
    }
  };
  add_file(shot.scene);
  try {
    const model::json scene = model::parse_json(read_file(shot.scene), shot.scene);
    if (scene.contains("skin") && scene["skin"].is_object() && scene["skin"].contains("mesh") &&
        scene["skin"]["mesh"].is_string())
      add_file(find_asset(parent_dir(shot.scene), scene["skin"]["mesh"].get<std::string>()));
  } catch (const Error&) {
  }
  if (shot.motion) add_file(shot.motion->bvh);
  return content_digest(all);
}

double unix_now() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

void write_batch(const BatchRecord& r, const Manifest& manifest) {
  nlohmann::ordered_json o;
  o["leman_batch_folder"] = kBatchVersion;
  o["manifest"] = r.manifest;
  o["leman"] = r.leman;
  o["mode"] = r.mode;
  o["job_id"] = r.job_id;
  o["created"] = r.created;
  nlohmann::ordered_json shots = nlohmann::ordered_json::array();
  for (const auto& s : r.shots)
    shots.push_back({{"name", s.name}, {"frames", s.frames}, {"fps", s.fps}, {"spec", s.spec}});
  o["shots"] = shots;
  // The manifest first: a batch.json always has its manifest beside it.
  write_file_atomic(join_path(r.dir, "manifest.json"), manifest_to_json(manifest));
  write_file_atomic(join_path(r.dir, "batch.json"), o.dump(2) + "\n");
}

BatchRecord read_batch_record(const std::string& dir) {
  const std::string path = join_path(dir, "batch.json");
  check(exists(path),
        dir + ": not a batch folder (no batch.json; `leman batch MANIFEST --out DIR` makes one)");
  const model::json j = read_json(path);
  const model::Node n(j, "", path);
  n.object({"leman_batch_folder", "manifest", "leman", "mode", "job_id", "created", "shots"});
  n["leman_batch_folder"].integer(1, kBatchVersion, "the batch folder version 1");
  BatchRecord r;
  r.dir = dir;
  r.manifest = n["manifest"].string("the manifest's path");
  r.leman = n["leman"].string("the leman binary's path");
  r.mode = n["mode"].string("\"local\" or \"slurm\"");
  if (r.mode != "local" && r.mode != "slurm") n["mode"].fail("\"local\" or \"slurm\"");
  r.job_id = n["job_id"].string("a Slurm job id or \"\"");
  r.created = n["created"].number(0, 1e12, "a unix time");
  const model::Node shots = n["shots"];
  for (size_t i = 0, count = shots.array("shots"); i < count; ++i) {
    const model::Node s = shots.at(i);
    s.object({"name", "frames", "fps", "spec"});
    r.shots.push_back(
        {s["name"].string("a shot name"), s["frames"].integer(1, 1000000, "a frame count"),
         s["fps"].number(1e-3, 1000, "frames per second"), s["spec"].string("a fingerprint")});
  }
  return r;
}

Manifest read_batch_manifest(const std::string& dir) {
  return read_manifest(join_path(dir, "manifest.json"));
}

std::optional<ShotRecord> read_shot_record(const std::string& shot_dir) {
  const std::string path = join_path(shot_dir, "status.json");
  if (!exists(path)) return std::nullopt;
  model::json j;
  try {
    j = read_json(path);
  } catch (const Error&) {
    return std::nullopt;  // written atomically, so only a foreign file gets here
  }
  if (!j.is_object()) return std::nullopt;
  ShotRecord r;
  try {
    r.state = j.value("state", "");
    r.attempts = j.value("attempts", 0);
    r.host = j.value("host", "");
    r.pid = j.value("pid", 0L);
    r.job = j.value("job", "");
    r.started = j.value("started", 0.0);
    r.finished = j.value("finished", 0.0);
    r.seconds = j.value("seconds", 0.0);
    r.exit_code = j.value("exit_code", 0);
    r.error = j.value("error", "");
    r.spec = j.value("spec", "");
    r.resumed = j.value("resumed", false);
  } catch (const nlohmann::json::exception&) {
    return std::nullopt;  // a key of the wrong type: not a status.json of ours
  }
  return r;
}

void write_shot_record(const std::string& shot_dir, const ShotRecord& r) {
  nlohmann::ordered_json o;
  o["state"] = r.state;
  o["attempts"] = r.attempts;
  o["host"] = r.host;
  o["pid"] = r.pid;
  o["job"] = r.job;
  o["started"] = r.started;
  o["finished"] = r.finished;
  o["seconds"] = r.seconds;
  o["exit_code"] = r.exit_code;
  o["error"] = r.error;
  o["spec"] = r.spec;
  o["resumed"] = r.resumed;
  write_file_atomic(join_path(shot_dir, "status.json"), o.dump(2) + "\n");
}

int frames_on_disk(const std::string& shot_dir, int limit) {
  int n = 0;
  char name[32];
  for (; n < limit; ++n) {
    std::snprintf(name, sizeof name, "skin_%04d.obj", n);
    if (exists(join_path(shot_dir, name))) continue;
    std::snprintf(name, sizeof name, "skin_%04d.ply", n);
    if (!exists(join_path(shot_dir, name))) break;
  }
  return n;
}

}  // namespace leman::app
