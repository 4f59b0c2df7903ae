#include "document/scene.h"

#include <algorithm>

#include "implicit/sculpt.h"

namespace leman::model {

bool Muscle::same_shape(const Muscle& o) const {
  const bool same_field =
      kind == MuscleKind::superquadric
          ? shape.axes == o.shape.axes && shape.e1 == o.shape.e1 && shape.e2 == o.shape.e2
          : blobby.keys == o.blobby.keys && blobby.threshold == o.blobby.threshold;
  const bool same_sculpt = (!sculpted && !o.sculpted) ||
                           (sculpted && o.sculpted && (sculpted == o.sculpted ||
                                                       implicit::identical(*sculpted, *o.sculpted)));
  return kind == o.kind && same_field && same_sculpt;
}

bool Muscle::operator==(const Muscle& o) const {
  return name == o.name && link == o.link && same_shape(o) && position == o.position &&
         rotation == o.rotation && span == o.span;
}

std::vector<double> Scene::activations_at(double t) const {
  std::vector<double> out(muscles.size(), 0.0);
  std::vector<ChannelKey> channel;
  for (size_t i = 0; i < muscles.size(); ++i) {
    if (!muscles[i].span) continue;
    out[i] = muscles[i].span->activation;
    channel.clear();
    for (const auto& k : animation.keys) {
      auto it = k.activations.find(muscles[i].name);
      if (it != k.activations.end())
        channel.push_back({k.time, it->second, k.tension, k.continuity, k.bias, k.ease_in, k.ease_out});
    }
    if (!channel.empty()) out[i] = std::clamp(evaluate_channel(channel, t), 0.0, 1.0);
  }
  return out;
}

int Scene::find_muscle(const std::string& n) const {
  for (size_t i = 0; i < muscles.size(); ++i)
    if (muscles[i].name == n) return int(i);
  return -1;
}

double scene_bytes(const Scene& s, const Scene* previous) {
  // Containers' own sizes plus a node or heap block (with the allocator's overhead) per element.
  auto str = [](const std::string& t) { return t.size() > 15 ? double(t.size()) + 17 : 0.0; };
  double b = sizeof(Scene) + str(s.name) + str(s.directory) + str(s.file);
  for (const auto& j : s.skeleton.joints) b += sizeof(Joint) + str(j.name) + 16 + double(j.dofs.size()) * sizeof(Dof);
  for (const auto& m : s.muscles) {
    b += sizeof(Muscle) + str(m.name) + str(m.link) + double(m.blobby.keys.size()) * sizeof(implicit::BlobKey);
    const bool shared = previous && std::any_of(previous->muscles.begin(), previous->muscles.end(),
                                                [&](const Muscle& o) { return o.sculpted == m.sculpted; });
    if (m.sculpted && !shared) b += m.sculpted->memory_bytes();
  }
  b += double(s.pins.size()) * (sizeof(PinRegion) + 16) + double(s.fat_paint.size() + s.tissue_paint.size()) * sizeof(PaintStroke);
  for (const auto* strokes : {&s.fat_paint, &s.tissue_paint})
    for (const auto& p : *strokes) b += double(p.path.size()) * sizeof(Vec3);
  for (const auto& k : s.animation.keys) {
    b += sizeof(KeyPosture);
    for (const auto& [name, v] : k.joints) b += 48 + 32 + str(name) + 24 + 16 + 8 * double(v.size());
    for (const auto& [name, v] : k.activations) b += 48 + 32 + str(name) + 8;
  }
  b += 8 * double(s.pose.dofs.size());
  if (s.skin_layers && !(previous && previous->skin_layers == s.skin_layers)) {
    const double n = double(s.skin_layers->mesh.vertices.rows());
    b += n * (3 + 4 + 3 + 3) * 8 + n * 2 * 4 + double(s.skin_layers->mesh.triangles.rows()) * 12;
  }
  return b;
}

bool Scene::operator==(const Scene& o) const {
  const bool same_layers = skin_layers == o.skin_layers ||
                           (skin_layers && o.skin_layers && *skin_layers == *o.skin_layers);
  return name == o.name && skeleton == o.skeleton && muscles == o.muscles &&
         implicit == o.implicit && skin == o.skin && fat == o.fat && tissue == o.tissue &&
         pins == o.pins && fat_paint == o.fat_paint && tissue_paint == o.tissue_paint &&
         animation == o.animation && simulation == o.simulation && pose == o.pose && same_layers;
}

}  // namespace leman::model
