/*=========================================================================
 *
 *  SpineReg: speed-up of population-parallel rigid registration.
 *
 *  A 3D/3D rigid registration (Euler3DTransform, 6 parameters) of two
 *  synthetic volumes with ITK's MeanSquaresImageToImageMetricv4 (one work
 *  unit per metric, so that all parallelism is across the population),
 *  optimised by CMA-ES for a fixed number of generations. Every metric clone
 *  has its own transform and shares the read-only images.
 *
 *  Usage:
 *    spineregPopulationParallelBenchmark [threads] [generations] [population] [size]
 *    mpirun -np K spineregPopulationParallelBenchmark [threads] ...   (K ranks)
 *  Prints wall time per generation and per evaluation, the best value and
 *  parameters (identical for every threads/ranks setting), and under MPI the
 *  measured round-trip latency of an empty batch, for the k-rank cost model
 *  in README.md.
 *
 *=========================================================================*/
#include "itkCMAEvolutionStrategyOptimizerv4.h"
#include "itkSpineRegMPIContext.h"

#include "itkEuler3DTransform.h"
#include "itkImage.h"
#include "itkImageRegionIteratorWithIndex.h"
#include "itkMeanSquaresImageToImageMetricv4.h"

#include <chrono>
#include <cmath>
#include <ctime>
#include <cstdlib>
#include <iomanip>
#include <iostream>

namespace
{
using ImageType = itk::Image<float, 3>;
using TransformType = itk::Euler3DTransform<double>;
using MetricType = itk::MeanSquaresImageToImageMetricv4<ImageType, ImageType>;

/** Smooth vertebra-like phantom: a body, two pedicles, a spinous process. */
double
Phantom(const itk::Point<double, 3> & p)
{
  struct Blob
  {
    double c[3], s[3], a;
  };
  const Blob blobs[] = { { { 0, 0, 0 }, { 14, 12, 10 }, 1000 },
                         { { -10, 14, 0 }, { 4, 8, 5 }, 700 },
                         { { 10, 14, 0 }, { 4, 8, 5 }, 700 },
                         { { 0, 30, -4 }, { 3, 9, 6 }, 900 } };
  double     v = 0.0;
  for (const Blob & b : blobs)
  {
    double q = 0.0;
    for (int i = 0; i < 3; ++i)
    {
      const double d = (p[i] - b.c[i]) / b.s[i];
      q += d * d;
    }
    v += b.a * std::exp(-0.5 * q);
  }
  return v;
}

ImageType::Pointer
MakeImage(unsigned size, const TransformType * inverseTruth)
{
  auto                img = ImageType::New();
  ImageType::SizeType sz;
  sz.Fill(size);
  img->SetRegions(sz);
  ImageType::SpacingType sp;
  sp.Fill(100.0 / size);
  img->SetSpacing(sp);
  ImageType::PointType o;
  o.Fill(-50.0);
  img->SetOrigin(o);
  img->Allocate();
  itk::ImageRegionIteratorWithIndex<ImageType> it(img, img->GetLargestPossibleRegion());
  for (; !it.IsAtEnd(); ++it)
  {
    ImageType::PointType p;
    img->TransformIndexToPhysicalPoint(it.GetIndex(), p);
    it.Set(static_cast<float>(Phantom(inverseTruth ? inverseTruth->TransformPoint(p) : p)));
  }
  return img;
}
} // namespace

int
main(int argc, char * argv[])
{
  itk::spinereg::MPIContext mpi(&argc, &argv);
  const unsigned            threads = argc > 1 ? static_cast<unsigned>(std::atoi(argv[1])) : 1u;
  const unsigned            generations = argc > 2 ? static_cast<unsigned>(std::atoi(argv[2])) : 20u;
  const unsigned            population = argc > 3 ? static_cast<unsigned>(std::atoi(argv[3])) : 12u;
  const unsigned            size = argc > 4 ? static_cast<unsigned>(std::atoi(argv[4])) : 40u;
  try
  {
    // Every rank builds the same pipeline.
    auto truth = TransformType::New();
    truth->SetRotation(0.08, -0.05, 0.1);
    TransformType::OutputVectorType t;
    t[0] = 4.0;
    t[1] = -3.0;
    t[2] = 2.5;
    truth->SetTranslation(t);
    auto inverse = TransformType::New();
    truth->GetInverse(inverse);
    ImageType::Pointer fixed = MakeImage(size, nullptr);
    ImageType::Pointer moving = MakeImage(size, inverse);
    auto               factory = [&]() {
      auto m = MetricType::New();
      m->SetFixedImage(fixed);
      m->SetMovingImage(moving);
      auto tr = TransformType::New();
      tr->SetIdentity();
      m->SetMovingTransform(tr);
      m->SetMaximumNumberOfWorkUnits(1);
      m->Initialize();
      return itk::ObjectToObjectMetricBase::Pointer(m.GetPointer());
    };
    itk::PopulationEvaluator::Pointer local = itk::spinereg::MakeLocalPopulationEvaluator(threads, factory);
    if (!mpi.IsMaster())
    {
      return mpi.WorkerLoop(local);
    }
    itk::PopulationEvaluator::Pointer evaluator = itk::spinereg::MakePopulationEvaluator(mpi, local);

    double latency = 0.0;
    if (mpi.GetSize() > 1)
    {
      const unsigned                       trips = 2000;
      const auto                           t0 = std::chrono::steady_clock::now();
      itk::PopulationEvaluator::ValuesType v;
      for (unsigned i = 0; i < trips; ++i)
      {
        evaluator->Evaluate({}, v);
      }
      latency = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() / trips;
    }

    itk::ObjectToObjectMetricBase::Pointer metric = factory();
    auto                                   opt = itk::CMAEvolutionStrategyOptimizerv4::New();
    opt->SetMetric(metric);
    itk::CMAEvolutionStrategyOptimizerv4::ScalesType scales(6);
    scales.Fill(1.0);
    scales[3] = scales[4] = scales[5] = 0.01; // 1 scaled unit = 100 mm
    opt->SetScales(scales);
    opt->SetInitialSigma(0.05); // 0.05 rad, 5 mm
    opt->SetPopulationSize(population);
    opt->SetNumberOfIterations(generations);
    opt->SetMaximumNumberOfEvaluations(0);
    opt->SetSeed(1);
    opt->SetPopulationEvaluator(evaluator);
    const std::clock_t c0 = std::clock();
    const auto         t0 = std::chrono::steady_clock::now();
    opt->StartOptimization();
    const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const double cpu = static_cast<double>(std::clock() - c0) / CLOCKS_PER_SEC; // this process, all threads
    const auto & best = opt->GetBestPosition();
    std::cout << std::setprecision(6) << "ranks " << mpi.GetSize() << " threads " << local->GetNumberOfWorkers()
              << " population " << population << " generations " << opt->GetCurrentIteration() << " evaluations "
              << opt->GetNumberOfEvaluations() << " wall_s " << wall << " cpu_s_rank0 " << cpu << " per_generation_ms "
              << 1e3 * wall / opt->GetCurrentIteration() << " per_evaluation_ms "
              << 1e3 * wall / opt->GetNumberOfEvaluations() << " latency_us " << 1e6 * latency << " best "
              << std::setprecision(17) << opt->GetBestValue() << std::setprecision(6) << " pose";
    for (unsigned i = 0; i < 6; ++i)
    {
      std::cout << " " << best[i];
    }
    std::cout << std::endl;
  }
  catch (const std::exception & e)
  {
    std::cerr << "rank " << mpi.GetRank() << ": " << e.what() << std::endl;
    return EXIT_FAILURE;
  }
  return EXIT_SUCCESS;
}
