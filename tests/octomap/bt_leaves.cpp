// Reads an OctoMap .bt file with the real library and prints every leaf:
// "x y z size occupied" (metres; occupied 1 or 0), after a first line "res R leaves N".
// Used by seamap's export tests to check what OctoMap reads back from our files.
#include <octomap/octomap.h>
#include <cstdio>

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: bt_leaves FILE.bt\n");
    return 2;
  }
  octomap::OcTree tree(0.1);
  if (!tree.readBinary(argv[1])) {
    std::fprintf(stderr, "bt_leaves: cannot read %s\n", argv[1]);
    return 1;
  }
  std::printf("res %.9g leaves %zu\n", tree.getResolution(), tree.getNumLeafNodes());
  for (auto it = tree.begin_leafs(), end = tree.end_leafs(); it != end; ++it) {
    std::printf("%.9g %.9g %.9g %.9g %d\n", it.getX(), it.getY(), it.getZ(), it.getSize(),
                tree.isNodeOccupied(*it) ? 1 : 0);
  }
  return 0;
}
