/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// GradientVolumeFilter in a lazy pipeline: its GradientVolume output drives
// VolumeGradientRenderingFilter and the metric without an Update() of the
// filter, a parameter change re-runs it, and the threaded stages give the
// same bits on any number of work units.
#include "itkImageSource.h"
#include "itkVolumeGradientMetricFixture.h"

using namespace vgtest;

namespace
{
/** A reader stand-in: the image's information comes from
 * GenerateOutputInformation and its voxels only from GenerateData (copied
 * from an image built in code); it counts how often it ran. */
template <typename TImage>
class LazySource : public itk::ImageSource<TImage>
{
public:
  ITK_DISALLOW_COPY_AND_MOVE(LazySource);
  using Self = LazySource;
  using Pointer = itk::SmartPointer<Self>;
  itkNewMacro(Self);
  itkTypeMacro(LazySource, ImageSource);

  void
  SetImage(const TImage * image)
  {
    m_Image = image;
    this->Modified();
  }
  unsigned int Runs{ 0 };

protected:
  LazySource() = default;
  void
  GenerateOutputInformation() override
  {
    TImage * out = this->GetOutput();
    out->CopyInformation(m_Image);
    out->SetLargestPossibleRegion(m_Image->GetLargestPossibleRegion());
  }
  void
  GenerateData() override
  {
    ++Runs;
    TImage * out = this->GetOutput();
    out->SetBufferedRegion(out->GetLargestPossibleRegion());
    out->Allocate();
    std::copy_n(
      m_Image->GetBufferPointer(), m_Image->GetLargestPossibleRegion().GetNumberOfPixels(), out->GetBufferPointer());
  }

private:
  typename TImage::ConstPointer m_Image;
};
using LazyCTSource = LazySource<CT>;
using LazyLabelSource = LazySource<itk::spinereg::LabelImageType>;

/** A label map on the grid of `grid`, `label` on its first `count` voxels (x fastest), 0 elsewhere. */
itk::spinereg::LabelImageType::Pointer
Labels(const itk::ImageBase<3> * grid, int label, size_t count)
{
  auto labels = itk::spinereg::LabelImageType::New();
  labels->CopyInformation(grid);
  labels->SetRegions(grid->GetLargestPossibleRegion());
  labels->Allocate();
  labels->FillBuffer(0);
  std::fill_n(labels->GetBufferPointer(), std::min(count, labels->GetBufferedRegion().GetNumberOfPixels()), label);
  return labels;
}

double
SumAbs(const Proj * image)
{
  double s = 0.0;
  for (size_t k = 0; k < image->GetBufferedRegion().GetNumberOfPixels(); ++k)
  {
    s += std::abs(static_cast<double>(image->GetBufferPointer()[k]));
  }
  return s;
}
} // namespace

TEST(GradientVolumePipeline, RenderingFromALazySourceUpdatesTheFilterAndReRunsItWhenModified)
{
  auto source = LazyCTSource::New();
  source->SetImage(MakeCT(40, 1.5, VertebraHU));
  auto gvf = GradientVolumeFilter::New();
  gvf->SetInput(source->GetOutput());
  gvf->SetThresholdValue(0.05);
  unsigned gvfRuns = 0; // the filter's GenerateData runs
  gvf->AddObserver(itk::StartEvent(), [&gvfRuns](const itk::EventObject &) { ++gvfRuns; });
  auto vgr = itk::VolumeGradientRenderingFilter::New();
  vgr->SetGradientVolume(gvf->GetGradientVolume());
  vgr->SetView(MakeView(20.0, 5.0, 64, 1.2));
  vgr->SetStepLength(0.8);
  EXPECT_EQ(source->Runs, 0u);
  EXPECT_TRUE(gvf->GetGradientVolume()->Voxels.empty());

  vgr->Update(); // the only Update(): it runs the source and the filter
  EXPECT_EQ(source->Runs, 1u);
  EXPECT_EQ(gvfRuns, 1u);
  const GradientVolume * gv = gvf->GetGradientVolume();
  const size_t           voxels5 = gv->Voxels.size();
  ASSERT_GT(voxels5, 0u);
  ASSERT_TRUE(gv->Octree.IsBuilt());
  const double u5 = SumAbs(vgr->GetGradientU());
  EXPECT_GT(u5, 0.0);
  EXPECT_TRUE(std::isfinite(u5));
  EXPECT_GT(SumAbs(vgr->GetGradientV()), 0.0);

  vgr->Update(); // nothing changed: nothing runs
  EXPECT_EQ(source->Runs, 1u);
  EXPECT_EQ(gvfRuns, 1u);

  gvf->SetThresholdValue(0.2); // Modified(): the next Update() re-runs the filter, not the source
  vgr->Update();
  EXPECT_EQ(source->Runs, 1u);
  EXPECT_EQ(gvfRuns, 2u);
  EXPECT_EQ(gvf->GetGradientVolume(), gv) << "the output object is refilled, not replaced";
  EXPECT_GT(gv->Voxels.size(), 3 * voxels5);
  EXPECT_NE(SumAbs(vgr->GetGradientU()), u5);

  source->Modified(); // upstream change: both run again
  vgr->Update();
  EXPECT_EQ(source->Runs, 2u);
  EXPECT_EQ(gvfRuns, 3u);
}

TEST(GradientVolumePipeline, MetricInitializeUpdatesTheFilter)
{
  const auto & F = Fixture();
  auto         source = LazyCTSource::New();
  source->SetImage(F.ct);
  auto gvf = GradientVolumeFilter::New();
  gvf->SetInput(source->GetOutput());
  gvf->SetThresholdValue(0.05); // as the fixture's volume
  auto m = VolumeGradientImageToImageMetric::New();
  m->SetGradientVolume(gvf->GetGradientVolume());
  auto T = itk::spinereg::RigidTransformType::New();
  T->SetFixedParameters(F.truth->GetFixedParameters());
  T->SetParameters(F.truth->GetParameters());
  m->SetTransform(T);
  m->SetMode(VolumeGradientImageToImageMetric::ModeEnum::VGC);
  m->SetXRaySmoothingSigma(1.0);
  m->AddView(F.views[0], F.xrays[0]);
  m->Initialize(); // no Update() of the filter before this
  EXPECT_EQ(source->Runs, 1u);
  EXPECT_EQ(gvf->GetGradientVolume()->Voxels.size(), F.gv->Voxels.size());
  EXPECT_EQ(m->GetValue(), F.Metric(VolumeGradientImageToImageMetric::ModeEnum::VGC, 1)->GetValue());
}

TEST(GradientVolumePipeline, ThreadedStagesGiveTheSameBitsOnAnyNumberOfWorkUnits)
{
  auto               ct = MakeCT(37, 1.3, VertebraHU); // odd sizes: uneven pieces
  auto               view = MakeView(-30.0, 10.0, 61, 1.3);
  auto               T = itk::spinereg::MakeRigidTransform(itk::Point<double, 3>(0.0), 0.05, -0.1, 0.1, 1.0, 2.0, -1.0);
  std::vector<float> gradient1, u1, v1;
  std::vector<float> positions1;
  itk::SizeValueType samples1 = 0;
  GradientVolume::Pointer gvKeep;
  for (unsigned units : { 1u, 3u, 8u })
  {
    auto gvf = GradientVolumeFilter::New();
    gvf->SetInput(ct);
    gvf->SetNumberOfWorkUnits(units);
    auto vgr = itk::VolumeGradientRenderingFilter::New();
    vgr->SetGradientVolume(gvf->GetGradientVolume());
    vgr->SetView(view);
    vgr->SetTransform(T);
    vgr->SetStepLength(0.6);
    vgr->SetNumberOfWorkUnits(units);
    vgr->Update();
    const float *      g = reinterpret_cast<const float *>(gvf->GetOutput()->GetBufferPointer());
    std::vector<float> gradient(g, g + 3 * ct->GetLargestPossibleRegion().GetNumberOfPixels());
    std::vector<float> positions;
    for (const auto & sv : gvf->GetGradientVolume()->Voxels)
    {
      positions.insert(positions.end(), sv.Position, sv.Position + 3);
      positions.insert(positions.end(), sv.Gradient, sv.Gradient + 3);
    }
    const auto         np = vgr->GetGradientU()->GetBufferedRegion().GetNumberOfPixels();
    std::vector<float> u(vgr->GetGradientU()->GetBufferPointer(), vgr->GetGradientU()->GetBufferPointer() + np);
    std::vector<float> v(vgr->GetGradientV()->GetBufferPointer(), vgr->GetGradientV()->GetBufferPointer() + np);
    if (units == 1)
    {
      gradient1 = gradient;
      positions1 = positions;
      u1 = u;
      v1 = v;
      samples1 = vgr->GetNumberOfSamples();
      gvKeep = gvf->GetGradientVolume();
      ASSERT_GT(SumAbs(vgr->GetGradientU()), 0.0);
      continue;
    }
    EXPECT_TRUE(gradient == gradient1) << units << " work units";
    EXPECT_TRUE(positions == positions1) << units << " work units";
    EXPECT_TRUE(u == u1) << units << " work units";
    EXPECT_TRUE(v == v1) << units << " work units";
    EXPECT_EQ(vgr->GetNumberOfSamples(), samples1) << units << " work units";
  }
  // The filter's pieces give the whole-view renderer's image (the metric's path).
  std::vector<float>       du(u1.size()), dv(v1.size());
  const itk::SizeValueType samples =
    itk::spinereg::detail::RenderGradientImages(*gvKeep, view, T, 0.6, true, du.data(), dv.data(), 2);
  EXPECT_TRUE(du == u1);
  EXPECT_TRUE(dv == v1);
  EXPECT_EQ(samples, samples1);
}

TEST(GradientVolumePipeline, TheMaskIsAPipelineInputCheckedAgainstTheCTOnceBothHeadersAreRead)
{
  auto ct = MakeCT(32, 1.5, VertebraHU);
  auto labels = Labels(ct, 4, ct->GetLargestPossibleRegion().GetNumberOfPixels() / 3); // the lowest third of the slices
  auto expected = GradientVolumeFilter::New();
  expected->SetInput(ct);
  expected->SetMaskImage(labels);
  expected->Update();
  const size_t maskedVoxels = expected->GetGradientVolume()->Voxels.size();
  ASSERT_GT(maskedVoxels, 0u);

  auto ctSource = LazyCTSource::New();
  ctSource->SetImage(ct);
  auto maskSource = LazyLabelSource::New();
  maskSource->SetImage(labels);
  auto gvf = GradientVolumeFilter::New();
  gvf->SetInput(ctSource->GetOutput());
  gvf->SetMaskImage(maskSource->GetOutput());
  auto vgr = itk::VolumeGradientRenderingFilter::New();
  vgr->SetGradientVolume(gvf->GetGradientVolume());
  vgr->SetView(MakeView(0.0, 0.0, 48, 1.5));
  vgr->Update();
  EXPECT_EQ(maskSource->Runs, 1u);
  EXPECT_EQ(gvf->GetGradientVolume()->Voxels.size(), maskedVoxels);

  // A mask on another grid: refused from the headers, before either source reads its voxels.
  maskSource->SetImage(Labels(MakeCT(32, 1.6, VertebraHU), 4, 32 * 32 * 32));
  ctSource->Modified();
  EXPECT_THROW(vgr->Update(), itk::ExceptionObject);
  EXPECT_EQ(maskSource->Runs, 1u);
  EXPECT_EQ(ctSource->Runs, 1u);
}
