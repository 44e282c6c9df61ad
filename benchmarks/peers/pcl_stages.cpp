// The thesis stages (sections 3.2 - 3.3, 4.2 - 4.3) written directly against PCL, frame by frame:
// amplitude threshold, pass-through on z, voxel grid, statistical outlier removal, k-NN normals and the
// normal limit on the obstacle branch; a finer voxel grid and three crop boxes on the hole branch.
// Reads the frames benchmarks/chain.py dumps and prints the mean milliseconds per frame of each stage.
//
//   pcl_stages FRAMES.bin amplitude=200 pass_min=0 pass_max=5 leaf=0.08 sor_k=20 sor_std=1
//              normals_k=100 normal_y=-0.2 hole_leaf=0.02 zone_width=0.6 zone_y=-0.05,0.05
//              zone_z=0.8,1.0 hole_points=50
//
// FRAMES.bin, little endian: "TOFNAVF1", uint32 frames, height, width; then per frame height x width x 3
// float32 camera-frame points (NaN where invalid) and height x width float32 amplitudes.
// Output: "stage,ms_per_frame" lines, then "total,..." and "count:NAME,..." lines that depend on every stage.

#include <pcl/common/point_tests.h>
#include <pcl/features/normal_3d.h>
#include <pcl/filters/crop_box.h>
#include <pcl/filters/passthrough.h>
#include <pcl/filters/statistical_outlier_removal.h>
#include <pcl/filters/voxel_grid.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <pcl/search/kdtree.h>

#include <array>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iostream>
#include <map>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

namespace {

using Cloud = pcl::PointCloud<pcl::PointXYZ>;
using Clock = std::chrono::steady_clock;

struct Frames {
  std::uint32_t count = 0, height = 0, width = 0;
  std::vector<float> points;     // count * height * width * 3
  std::vector<float> amplitude;  // count * height * width
};

Frames read_frames(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error(path + ": cannot open");
  char magic[8];
  in.read(magic, 8);
  if (!in || std::memcmp(magic, "TOFNAVF1", 8) != 0) throw std::runtime_error(path + ": expected TOFNAVF1");
  Frames f;
  in.read(reinterpret_cast<char*>(&f.count), 4);
  in.read(reinterpret_cast<char*>(&f.height), 4);
  in.read(reinterpret_cast<char*>(&f.width), 4);
  const std::size_t pixels = std::size_t(f.height) * f.width;
  f.points.resize(f.count * pixels * 3);
  f.amplitude.resize(f.count * pixels);
  for (std::uint32_t i = 0; i < f.count; ++i) {
    in.read(reinterpret_cast<char*>(f.points.data() + i * pixels * 3), std::streamsize(pixels * 3 * 4));
    in.read(reinterpret_cast<char*>(f.amplitude.data() + i * pixels), std::streamsize(pixels * 4));
  }
  if (!in) throw std::runtime_error(path + ": shorter than its header says");
  return f;
}

std::map<std::string, std::string> parse_args(int argc, char** argv) {
  std::map<std::string, std::string> args;
  for (int i = 2; i < argc; ++i) {
    const std::string a = argv[i];
    const auto eq = a.find('=');
    if (eq == std::string::npos) throw std::runtime_error("expected key=value, got " + a);
    args[a.substr(0, eq)] = a.substr(eq + 1);
  }
  return args;
}

double number(const std::map<std::string, std::string>& args, const std::string& key) {
  const auto it = args.find(key);
  if (it == args.end()) throw std::runtime_error("missing " + key + "=...");
  return std::stod(it->second);
}

std::array<double, 2> pair(const std::map<std::string, std::string>& args, const std::string& key) {
  const auto it = args.find(key);
  if (it == args.end()) throw std::runtime_error("missing " + key + "=LO,HI");
  std::stringstream s(it->second);
  std::array<double, 2> v{};
  char comma = 0;
  s >> v[0] >> comma >> v[1];
  if (!s || comma != ',') throw std::runtime_error(key + ": expected LO,HI");
  return v;
}

class Timer {
 public:
  explicit Timer(std::vector<double>& total) : total_(total) {}
  void lap(std::size_t stage) {
    const auto now = Clock::now();
    total_[stage] += std::chrono::duration<double, std::milli>(now - last_).count();
    last_ = now;
  }
  void restart() { last_ = Clock::now(); }

 private:
  std::vector<double>& total_;
  Clock::time_point last_ = Clock::now();
};

}  // namespace

int main(int argc, char** argv) {
  try {
    if (argc < 2) throw std::runtime_error("usage: pcl_stages FRAMES.bin key=value ...");
    const auto args = parse_args(argc, argv);
    const Frames frames = read_frames(argv[1]);
    const float amplitude = float(number(args, "amplitude"));
    const double pass_min = number(args, "pass_min"), pass_max = number(args, "pass_max");
    const float leaf = float(number(args, "leaf")), hole_leaf = float(number(args, "hole_leaf"));
    const int sor_k = int(number(args, "sor_k")), normals_k = int(number(args, "normals_k"));
    const double sor_std = number(args, "sor_std"), normal_y = number(args, "normal_y");
    const double half = number(args, "zone_width") / 2.0;
    const auto zone_y = pair(args, "zone_y"), zone_z = pair(args, "zone_z");
    const std::size_t hole_points = std::size_t(number(args, "hole_points"));

    const std::vector<std::string> names{"amplitude", "pass_through", "voxel",      "outliers",
                                         "normals",   "classify",     "hole_voxel", "hole_zones"};
    std::vector<double> ms(names.size(), 0.0);
    const std::size_t pixels = std::size_t(frames.height) * frames.width;
    std::size_t obstacles = 0, voxels = 0, holes = 0;

    pcl::PassThrough<pcl::PointXYZ> pass;
    pass.setFilterFieldName("z");
    pass.setFilterLimits(float(pass_min), float(pass_max));
    pcl::VoxelGrid<pcl::PointXYZ> grid;
    grid.setLeafSize(leaf, leaf, leaf);
    pcl::VoxelGrid<pcl::PointXYZ> fine_grid;
    fine_grid.setLeafSize(hole_leaf, hole_leaf, hole_leaf);
    pcl::StatisticalOutlierRemoval<pcl::PointXYZ> sor;
    sor.setMeanK(sor_k);
    sor.setStddevMulThresh(sor_std);
    pcl::NormalEstimation<pcl::PointXYZ, pcl::Normal> estimate;
    estimate.setKSearch(normals_k);
    estimate.setViewPoint(0.0f, 0.0f, 0.0f);  // oriented to the camera
    std::array<pcl::CropBox<pcl::PointXYZ>, 3> zones;
    for (int z = 0; z < 3; ++z) {  // left, centre, right: x bands of one zone width each
      const double lo = (2 * z - 3) * half;
      zones[z].setMin(Eigen::Vector4f(float(lo), float(zone_y[0]), float(zone_z[0]), 1.0f));
      zones[z].setMax(Eigen::Vector4f(float(lo + 2 * half), float(zone_y[1]), float(zone_z[1]), 1.0f));
    }

    Timer timer(ms);
    for (std::uint32_t i = 0; i < frames.count; ++i) {
      const float* pts = frames.points.data() + i * pixels * 3;
      const float* amp = frames.amplitude.data() + i * pixels;
      timer.restart();
      Cloud::Ptr cloud(new Cloud);
      cloud->reserve(pixels);
      for (std::size_t p = 0; p < pixels; ++p) {
        const float x = pts[3 * p], y = pts[3 * p + 1], z = pts[3 * p + 2];
        if (amp[p] >= amplitude && std::isfinite(x) && std::isfinite(y) && std::isfinite(z))
          cloud->push_back(pcl::PointXYZ(x, y, z));
      }
      timer.lap(0);
      Cloud::Ptr passed(new Cloud);
      pass.setInputCloud(cloud);
      pass.filter(*passed);
      timer.lap(1);
      Cloud::Ptr coarse(new Cloud);
      grid.setInputCloud(passed);
      grid.filter(*coarse);
      timer.lap(2);
      Cloud::Ptr kept(new Cloud);
      sor.setInputCloud(coarse);
      sor.filter(*kept);
      timer.lap(3);
      pcl::PointCloud<pcl::Normal> normals;
      estimate.setInputCloud(kept);
      estimate.setSearchMethod(pcl::search::KdTree<pcl::PointXYZ>::Ptr(new pcl::search::KdTree<pcl::PointXYZ>));
      estimate.compute(normals);
      timer.lap(4);
      for (const auto& n : normals.points)
        if (!(n.normal_y <= normal_y)) ++obstacles;  // NaN normals count as obstacles, as in the thesis limit
      voxels += kept->size();
      timer.lap(5);
      Cloud::Ptr fine(new Cloud);
      fine_grid.setInputCloud(passed);
      fine_grid.filter(*fine);
      timer.lap(6);
      for (auto& zone : zones) {
        Cloud inside;
        zone.setInputCloud(fine);
        zone.filter(inside);
        if (inside.size() < hole_points) ++holes;
      }
      timer.lap(7);
    }
    const double n = frames.count > 0 ? double(frames.count) : 1.0;
    double total = 0.0;
    std::printf("stage,ms_per_frame\n");
    for (std::size_t s = 0; s < names.size(); ++s) {
      std::printf("%s,%.4f\n", names[s].c_str(), ms[s] / n);
      total += ms[s] / n;
    }
    std::printf("total,%.4f\n", total);
    std::printf("count:frames,%u\ncount:voxels_per_frame,%.1f\ncount:obstacle_voxels,%zu\ncount:hole_zones,%zu\n",
                frames.count, double(voxels) / n, obstacles, holes);
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "pcl_stages: error: %s\n", e.what());
    return 2;
  }
}
