/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// Time per simulation + LC2 evaluation for ultrasound grids of n^3 voxels at
// 1 mm (default n = 80, 160, 320), CT of the same extent, beam along +z.
// Usage: SpineRegUltrasoundBenchmark [n ...]
#include "itkLC2Metric.h"
#include "itkEuler3DTransform.h"
#include "itkImageRegionIteratorWithIndex.h"

#include <chrono>
#include <ctime>
#include <cmath>
#include <iostream>
#include <random>

int
main(int argc, char * argv[])
{
  std::vector<unsigned> sizes;
  for (int i = 1; i < argc; ++i)
  {
    sizes.push_back(static_cast<unsigned>(std::atoi(argv[i])));
  }
  if (sizes.empty())
  {
    sizes = { 80, 160, 320 };
  }
  using namespace itk::spinereg;
  std::cout << "threads: " << itk::MultiThreaderBase::GetGlobalDefaultNumberOfThreads() << std::endl;
  for (unsigned n : sizes)
  {
    auto                    ct = CTImageType::New();
    CTImageType::RegionType r;
    r.SetSize({ { n + 20, n + 20, n + 20 } });
    ct->SetRegions(r);
    ct->Allocate();
    std::mt19937                    rng(1);
    std::normal_distribution<float> g(0.0f, 20.0f);
    for (itk::ImageRegionIteratorWithIndex<CTImageType> it(ct, r); !it.IsAtEnd(); ++it)
    {
      const auto   i = it.GetIndex();
      const double z = i[2] - 0.5 * n - 10.0 * std::sin(0.1 * i[0]) * std::cos(0.13 * i[1]);
      it.Set(static_cast<float>((z > 0 ? 900.0 : 30.0) + g(rng)));
    }
    auto                            us = UltrasoundImageType::New();
    UltrasoundImageType::RegionType ur;
    ur.SetSize({ { n, n, n } });
    us->SetRegions(ur);
    UltrasoundImageType::PointType o;
    o.Fill(10.0);
    us->SetOrigin(o);
    us->Allocate();
    std::uniform_real_distribution<float> u(0.0f, 255.0f);
    for (itk::ImageRegionIteratorWithIndex<UltrasoundImageType> it(us, ur); !it.IsAtEnd(); ++it)
    {
      it.Set(u(rng));
    }
    auto t = itk::Euler3DTransform<double>::New();
    t->SetRotation(0.02, 0.01, -0.03);
    auto m = itk::LC2Metric::New();
    m->SetFixedImage(us);
    m->SetMovingImage(ct);
    m->SetMovingTransform(t);
    itk::Vector<double, 3> d;
    d[0] = 0.0;
    d[1] = 0.0;
    d[2] = 1.0;
    m->SetBeamDirection(d);
    m->Initialize();
    m->GetValue(); // warm-up
    const int     reps = n >= 320 ? 3 : 10;
    const auto    t0 = std::chrono::steady_clock::now();
    const clock_t c0 = std::clock();
    double        v = 0.0;
    for (int k = 0; k < reps; ++k)
    {
      auto p = t->GetParameters();
      p[3] = 0.1 * k;
      t->SetParameters(p);
      v += m->GetValue();
    }
    const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count() / reps;
    const double cpu = 1000.0 * double(std::clock() - c0) / CLOCKS_PER_SEC / reps;
    // CPU time is reported too: on a shared, loaded machine wall time overstates the cost.
    std::cout << "grid " << n << "^3 (1 mm): " << ms << " ms wall, " << cpu
              << " ms CPU (all threads) per simulation + LC2 evaluation (-LC2 mean " << v / reps << ")" << std::endl;
  }
  return 0;
}
