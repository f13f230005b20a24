#include <cstdio>

#include "cli/commands.h"
#include "scenario/dataset.h"

namespace awm {

int run_dataset_info(const std::string& path) {
  const DatasetReader reader(path);
  std::fputs(format_summary(summarize(reader)).c_str(), stdout);
  return 0;
}

}  // namespace awm
