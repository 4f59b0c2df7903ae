#include "model/scene.h"

namespace leman::model {

int Scene::find_muscle(const std::string& n) const {
  for (size_t i = 0; i < muscles.size(); ++i)
    if (muscles[i].name == n) return int(i);
  return -1;
}

bool Scene::operator==(const Scene& o) const {
  return name == o.name && skeleton == o.skeleton && muscles == o.muscles &&
         implicit == o.implicit && skin == o.skin && fat == o.fat && tissue == o.tissue &&
         pins == o.pins && animation == o.animation && simulation == o.simulation &&
         pose == o.pose;
}

}  // namespace leman::model
