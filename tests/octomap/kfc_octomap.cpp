// Maps a KFC1 file of fused keyframes with the real OctoMap library (insertPointCloud from
// each keyframe's sensor origin, 3 m maximum range, 2.5 cm voxels unless given) and prints
// the same summary line as `seamap map`, so both can be timed on one file in one run.
// With a third argument, writes the resulting tree there as .bt.
#include <octomap/octomap.h>
#include <algorithm>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <fstream>
#include <vector>

template <typename T> static bool get(std::ifstream& in, T& v) {
  return static_cast<bool>(in.read(reinterpret_cast<char*>(&v), sizeof v));
}

int main(int argc, char** argv) {
  if (argc < 2 || argc > 4) {
    std::fprintf(stderr, "usage: kfc_octomap FILE.kfc [RESOLUTION [OUT.bt]]\n");
    return 2;
  }
  std::ifstream in(argv[1], std::ios::binary);
  char magic[4];
  uint32_t count = 0;
  if (!in.read(magic, 4) || std::string(magic, 4) != "KFC1" || !get(in, count)) {
    std::fprintf(stderr, "kfc_octomap: %s is not a KFC1 file\n", argv[1]);
    return 1;
  }
  octomap::OcTree tree(argc >= 3 ? std::atof(argv[2]) : 0.025);
  std::vector<double> ms;
  size_t points = 0;
  auto start = std::chrono::steady_clock::now();
  for (uint32_t k = 0; k < count; ++k) {
    double stamp;
    float o[3];
    uint32_t n;
    if (!get(in, stamp) || !get(in, o) || !get(in, n)) {
      std::fprintf(stderr, "kfc_octomap: truncated at keyframe %u\n", k);
      return 1;
    }
    octomap::Pointcloud cloud;
    cloud.reserve(n);
    for (uint32_t i = 0; i < n; ++i) {
      float p[4];
      if (!get(in, p)) {
        std::fprintf(stderr, "kfc_octomap: truncated in keyframe %u\n", k);
        return 1;
      }
      cloud.push_back(p[0], p[1], p[2]);
    }
    points += n;
    auto t0 = std::chrono::steady_clock::now();
    tree.insertPointCloud(cloud, octomap::point3d(o[0], o[1], o[2]), 3.0);
    ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
  }
  double total = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  double mean = 0;
  for (double m : ms) mean += m;
  mean /= std::max<size_t>(ms.size(), 1);
  std::sort(ms.begin(), ms.end());
  size_t occupied = 0;
  for (auto it = tree.begin_leafs(), end = tree.end_leafs(); it != end; ++it) {
    if (tree.isNodeOccupied(*it)) {
      double cells = it.getSize() / tree.getResolution();
      occupied += static_cast<size_t>(cells * cells * cells + 0.5);
    }
  }
  if (argc == 4 && !tree.writeBinary(argv[3])) {
    std::fprintf(stderr, "kfc_octomap: cannot write %s\n", argv[3]);
    return 1;
  }
  std::printf("keyframes=%u points=%zu mean_ms=%.3f median_ms=%.3f total_s=%.3f occupied=%zu\n", count, points,
              mean, ms.empty() ? 0.0 : ms[ms.size() / 2], total, occupied);
  return 0;
}
