/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkSpinePhantomGenerator.h"
#include "itkSpineRegThreading.h"
#include "itkSpinePhantomModel.h"

#include "itkMultiThreaderBase.h"
#include "itkSpineRegLabelUtilities.h"
#include "vnl/algo/vnl_determinant.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <sstream>

namespace itk
{
using namespace spinereg::phantom;

namespace
{
const double       kNominalHU[SpinePhantomGenerator::NumberOfTissues] = { -1000.0, 40.0, -100.0, 50.0,  35.0,
                                                                          15.0,    95.0, 80.0,   250.0, 1250.0 };
const char * const kTissueNames[SpinePhantomGenerator::NumberOfTissues] = {
  "air", "skin",         "fat",          "muscle",          "soft tissue",
  "CSF", "disc annulus", "disc nucleus", "cancellous bone", "cortical bone"
};
// Water-equivalent soft tissue (g/cm^3) and ICRU cortical bone (g/cm^3). Fat
// attenuates about 12% less than water at diagnostic energies (lower density
// and effective Z); cancellous bone is marrow plus ~0.22 g/cm^3 of bone
// material (apparent density of lumbar trabecular bone).
const double kSoftDensity[SpinePhantomGenerator::NumberOfTissues] = { 0.0,  1.09, 0.88, 1.05, 1.04,
                                                                      1.01, 1.10, 1.05, 0.93, 0.0 };
const double kBoneDensity[SpinePhantomGenerator::NumberOfTissues] = {
  0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.22, 1.85
};
void
CheckGrid(const ImageBase<3> * grid)
{
  if (!grid)
  {
    itkGenericExceptionMacro(<< "SpinePhantomGenerator: no grid given");
  }
  const auto size = grid->GetLargestPossibleRegion().GetSize();
  if (size[0] == 0 || size[1] == 0 || size[2] == 0)
  {
    itkGenericExceptionMacro(<< "SpinePhantomGenerator: the grid is empty (size " << size << ")");
  }
  for (unsigned d = 0; d < 3; ++d)
  {
    if (!(grid->GetSpacing()[d] > 0.0) || !std::isfinite(grid->GetSpacing()[d]) || !std::isfinite(grid->GetOrigin()[d]))
    {
      itkGenericExceptionMacro(<< "SpinePhantomGenerator: the grid has a non-positive or non-finite spacing/origin");
    }
  }
  if (std::abs(vnl_determinant(grid->GetDirection().GetVnlMatrix().as_matrix())) < 1e-6)
  {
    itkGenericExceptionMacro(<< "SpinePhantomGenerator: the grid's direction matrix is singular");
  }
}

template <typename TImage>
typename TImage::Pointer
AllocateLike(const ImageBase<3> * grid)
{
  auto img = TImage::New();
  img->SetRegions(grid->GetLargestPossibleRegion());
  img->SetOrigin(grid->GetOrigin());
  img->SetSpacing(grid->GetSpacing());
  img->SetDirection(grid->GetDirection());
  img->Allocate();
  return img;
}
} // namespace

SpinePhantomGenerator::SpinePhantomGenerator()
{
  m_Direction.SetIdentity();
  this->SetPreset(SizePreset::Full);
}

void
SpinePhantomGenerator::SetPreset(SizePreset preset)
{
  m_Preset = preset;
  if (preset == SizePreset::Full)
  {
    m_Spacing[0] = 0.7;
    m_Spacing[1] = 0.7;
    m_Spacing[2] = 1.0;
  }
  else
  {
    m_Spacing.Fill(2.0);
  }
  this->Modified();
}

void
SpinePhantomGenerator::SetDirection(const DirectionType & direction)
{
  const auto I = direction.GetVnlMatrix() * direction.GetTranspose();
  for (unsigned r = 0; r < 3; ++r)
  {
    for (unsigned c = 0; c < 3; ++c)
    {
      if (!std::isfinite(direction(r, c)) || std::abs(I(r, c) - (r == c ? 1.0 : 0.0)) > 1e-6)
      {
        itkExceptionMacro(<< "the direction matrix must be orthonormal");
      }
    }
  }
  m_Direction = direction;
  this->Modified();
}

void
SpinePhantomGenerator::SetLevels(int firstLabel, int lastLabel)
{
  if (firstLabel < 20 || lastLabel > 24 || firstLabel > lastLabel)
  {
    itkExceptionMacro(<< "levels must be a range within L1..L5 (labels 20..24), got " << firstLabel << ".."
                      << lastLabel);
  }
  m_FirstLevel = firstLabel;
  m_LastLevel = lastLabel;
  this->Modified();
}

void
SpinePhantomGenerator::SetLevels(const std::string & levels)
{
  const auto dash = levels.find('-');
  const int  a = spinereg::VertebraLabelFromName(levels.substr(0, dash));
  const int  b = dash == std::string::npos ? a : spinereg::VertebraLabelFromName(levels.substr(dash + 1));
  if (a < 20 || a > 24 || b < 20 || b > 24 || a > b)
  {
    itkExceptionMacro(<< "levels \"" << levels
                      << "\" are not a range within L1-L5 (e.g. \"L1-L5\", \"L2-L4\", \"L3\")");
  }
  this->SetLevels(a, b);
}

void
SpinePhantomGenerator::SetVertebraPerturbation(int label, const RigidTransformType * perturbation)
{
  if (perturbation)
  {
    auto copy = RigidTransformType::New();
    copy->SetFixedParameters(perturbation->GetFixedParameters());
    copy->SetParameters(perturbation->GetParameters());
    m_Perturbations[label] = copy;
  }
  else
  {
    m_Perturbations.erase(label);
  }
  this->Modified();
}

void
SpinePhantomGenerator::ClearVertebraPerturbations()
{
  m_Perturbations.clear();
  this->Modified();
}

void
SpinePhantomGenerator::CheckParameters() const
{
  for (unsigned d = 0; d < 3; ++d)
  {
    if (!(m_Spacing[d] > 0.05) || !std::isfinite(m_Spacing[d]) || m_Spacing[d] > 20.0)
    {
      itkExceptionMacro(<< "spacing must be finite, within 0.05..20 mm; got " << m_Spacing);
    }
  }
  if (!std::isfinite(m_CurvatureDegrees) || std::abs(m_CurvatureDegrees) > 90.0)
  {
    itkExceptionMacro(<< "curvature must be finite with |curvature| <= 90 degrees; got " << m_CurvatureDegrees);
  }
  if (!std::isfinite(m_NoiseSigmaHU) || m_NoiseSigmaHU < 0.0)
  {
    itkExceptionMacro(<< "noise sigma must be finite and >= 0; got " << m_NoiseSigmaHU);
  }
  if (!std::isfinite(m_CorticalThicknessMM) || !(m_CorticalThicknessMM > 0.0) || m_CorticalThicknessMM > 5.0)
  {
    itkExceptionMacro(<< "cortical thickness must be within (0, 5] mm; got " << m_CorticalThicknessMM);
  }
  for (const auto & kv : m_Perturbations)
  {
    if (kv.first < m_FirstLevel || kv.first > m_LastLevel)
    {
      itkExceptionMacro(<< "a perturbation is set for label " << kv.first << ", which is not among the levels "
                        << m_FirstLevel << ".." << m_LastLevel);
    }
  }
}

namespace
{
Model
BuildModelFor(int                                                          first,
              int                                                          last,
              double                                                       curvature,
              double                                                       shell,
              const std::map<int, spinereg::RigidTransformType::Pointer> & perturbations)
{
  std::map<int, Affine> pert;
  for (const auto & kv : perturbations)
  {
    pert[kv.first] = AffineFromTransform(kv.second);
  }
  return BuildModel(first, last, curvature, shell, pert);
}
} // namespace

void
SpinePhantomGenerator::Update()
{
  this->CheckParameters();
  const double shell = std::max(m_CorticalThicknessMM, 0.6 * std::max({ m_Spacing[0], m_Spacing[1], m_Spacing[2] }));
  const Model  model = BuildModelFor(m_FirstLevel, m_LastLevel, m_CurvatureDegrees, shell, m_Perturbations);

  // Field of view (CT physical space, centred on the spine).
  double       lo[3], hi[3];
  const double zlo = model.SpineZMin - 12.0;
  const double zhi = model.SpineZMax + 12.0;
  if (m_Preset == SizePreset::Full)
  {
    lo[0] = -(kOutlineA + 10.0);
    hi[0] = kOutlineA + 10.0;
    lo[1] = kOutlineY - kOutlineB - 10.0;
    hi[1] = kOutlineY + kOutlineB + 10.0;
  }
  else
  {
    lo[0] = -70.0;
    hi[0] = 70.0;
    lo[1] = -50.0;
    hi[1] = kOutlineY + kOutlineB + 12.0;
  }
  lo[2] = zlo;
  hi[2] = zhi;
  CTImageType::SizeType size;
  double                centre[3];
  for (unsigned d = 0; d < 3; ++d)
  {
    size[d] = static_cast<SizeValueType>(std::ceil((hi[d] - lo[d]) / m_Spacing[d]));
    centre[d] = 0.5 * (lo[d] + hi[d]);
  }
  CTImageType::PointType origin;
  for (unsigned r = 0; r < 3; ++r)
  {
    origin[r] = centre[r];
    for (unsigned c = 0; c < 3; ++c)
    {
      origin[r] -= m_Direction(r, c) * 0.5 * (size[c] - 1.0) * m_Spacing[c];
    }
  }
  auto ct = CTImageType::New();
  ct->SetRegions(CTImageType::RegionType(size));
  ct->SetOrigin(origin);
  ct->SetSpacing(m_Spacing);
  ct->SetDirection(m_Direction);
  ct->Allocate();
  auto labels = LabelImageType::New();
  labels->CopyInformation(ct);
  labels->SetRegions(ct->GetLargestPossibleRegion());
  labels->Allocate();

  std::vector<Affine> ident(model.Vertebrae.size(), IdentityAffine());
  const Placement     pl = MakePlacement(model, IdentityAffine(), ident, ct);
  float *             ctBuf = ct->GetBufferPointer();
  unsigned char *     labBuf = labels->GetBufferPointer();
  const double        sigma = m_NoiseSigmaHU;
  const unsigned      seed = m_Seed;
  const SizeValueType nx = size[0], ny = size[1];

  auto mt = spinereg::MakeThreader(m_NumberOfWorkUnits);
  mt->ParallelizeArray(
    0,
    size[2],
    [&](SizeValueType k) {
      std::seed_seq                    seq{ seed, static_cast<unsigned>(k), 0x5eedu };
      std::mt19937                     rng(seq);
      std::normal_distribution<double> noise(0.0, 1.0);
      SizeValueType                    off = k * nx * ny;
      for (SizeValueType j = 0; j < ny; ++j)
      {
        for (SizeValueType i = 0; i < nx; ++i, ++off)
        {
          const long   idx[3] = { static_cast<long>(i), static_cast<long>(j), static_cast<long>(k) };
          const double ci[3] = { static_cast<double>(i), static_cast<double>(j), static_cast<double>(k) };
          double       p[3];
          ApplyAffine(pl.IndexToPhysical, ci, p);
          const Sample s = EvaluateSample(model, pl, p, idx);
          double       hu = kNominalHU[static_cast<unsigned>(s.Class)];
          if (sigma > 0.0)
          {
            hu += sigma * noise(rng);
          }
          ctBuf[off] = static_cast<float>(hu);
          labBuf[off] = s.Label;
        }
      }
    },
    nullptr);
  m_CT = ct;
  m_Labels = labels;
}

SpinePhantomGenerator::CTImageType *
SpinePhantomGenerator::GetCT() const
{
  if (!m_CT)
  {
    itkExceptionMacro(<< "GetCT() before Update()");
  }
  return m_CT.GetPointer();
}

SpinePhantomGenerator::LabelImageType *
SpinePhantomGenerator::GetLabels() const
{
  if (!m_Labels)
  {
    itkExceptionMacro(<< "GetLabels() before Update()");
  }
  return m_Labels.GetPointer();
}

std::vector<int>
SpinePhantomGenerator::GetVertebraLabels() const
{
  std::vector<int> out;
  for (int l = m_FirstLevel; l <= m_LastLevel; ++l)
  {
    out.push_back(l);
  }
  return out;
}

std::map<int, SpinePhantomGenerator::PointType>
SpinePhantomGenerator::GetVertebraCenters() const
{
  this->CheckParameters();
  const Model              model = BuildModelFor(m_FirstLevel, m_LastLevel, m_CurvatureDegrees, 1.0, m_Perturbations);
  std::map<int, PointType> out;
  for (const auto & v : model.Vertebrae)
  {
    PointType c;
    for (unsigned r = 0; r < 3; ++r)
    {
      c[r] = v.LocalToCT[9 + r];
    }
    out[v.Label] = c;
  }
  return out;
}

SpinePhantomGenerator::RigidTransformType::Pointer
SpinePhantomGenerator::GetVertebraTransform(int label) const
{
  this->CheckParameters();
  const Model model = BuildModelFor(m_FirstLevel, m_LastLevel, m_CurvatureDegrees, 1.0, m_Perturbations);
  for (const auto & v : model.Vertebrae)
  {
    if (v.Label == label)
    {
      auto                                 t = RigidTransformType::New();
      RigidTransformType::MatrixType       M;
      RigidTransformType::OutputVectorType o;
      for (unsigned r = 0; r < 3; ++r)
      {
        for (unsigned c = 0; c < 3; ++c)
        {
          M(r, c) = v.LocalToCT[3 * r + c];
        }
        o[r] = v.LocalToCT[9 + r];
      }
      t->SetMatrix(M, 1e-6);
      t->SetOffset(o);
      return t;
    }
  }
  itkExceptionMacro(<< "label " << label << " is not among the levels " << m_FirstLevel << ".." << m_LastLevel);
}

void
SpinePhantomGenerator::GetVertebraBoundingBox(int label, PointType & lower, PointType & upper) const
{
  this->CheckParameters();
  const Model model = BuildModelFor(m_FirstLevel, m_LastLevel, m_CurvatureDegrees, 1.0, m_Perturbations);
  for (const auto & v : model.Vertebrae)
  {
    if (v.Label != label)
    {
      continue;
    }
    lower.Fill(std::numeric_limits<double>::max());
    upper.Fill(-std::numeric_limits<double>::max());
    for (unsigned corner = 0; corner < 8; ++corner)
    {
      const double q[3] = { (corner & 1) ? v.LocalUpper[0] : v.LocalLower[0],
                            (corner & 2) ? v.LocalUpper[1] : v.LocalLower[1],
                            (corner & 4) ? v.LocalUpper[2] : v.LocalLower[2] };
      double p[3];
      ApplyAffine(v.LocalToCT, q, p);
      for (unsigned r = 0; r < 3; ++r)
      {
        lower[r] = std::min(lower[r], p[r]);
        upper[r] = std::max(upper[r], p[r]);
      }
    }
    return;
  }
  itkExceptionMacro(<< "label " << label << " is not among the levels " << m_FirstLevel << ".." << m_LastLevel);
}

void
SpinePhantomGenerator::GetBodyBoundingBox(double marginZ, PointType & lower, PointType & upper) const
{
  this->CheckParameters();
  const Model model = BuildModelFor(m_FirstLevel, m_LastLevel, m_CurvatureDegrees, 1.0, m_Perturbations);
  lower[0] = -kOutlineA;
  upper[0] = kOutlineA;
  lower[1] = kOutlineY - kOutlineB;
  upper[1] = kOutlineY + kOutlineB;
  lower[2] = model.SpineZMin - marginZ;
  upper[2] = model.SpineZMax + marginZ;
}

namespace
{
// Placement of the intraoperative anatomy on a world grid.
Placement
WorldPlacement(const Model & model, const spinereg::CaseTruth & truth, const ImageBase<3> * grid)
{
  if (!truth.Global)
  {
    itkGenericExceptionMacro(<< "SpinePhantomGenerator: the case truth has no global pose");
  }
  const Affine        g = AffineFromTransform(truth.Global);
  std::vector<Affine> vert;
  for (const auto & v : model.Vertebrae)
  {
    if (truth.Vertebrae.empty())
    {
      vert.push_back(g);
      continue;
    }
    const auto it = truth.Vertebrae.find(v.Label);
    if (it == truth.Vertebrae.end() || !it->second)
    {
      itkGenericExceptionMacro(<< "SpinePhantomGenerator: the case truth has no pose for vertebra "
                               << spinereg::VertebraName(v.Label) << " (label " << v.Label << ")");
    }
    vert.push_back(AffineFromTransform(it->second));
  }
  return MakePlacement(model, g, vert, grid);
}
} // namespace

SpinePhantomGenerator::MaterialVolumes
SpinePhantomGenerator::GenerateMaterialVolumes(const ImageBase<3> *        worldGrid,
                                               const spinereg::CaseTruth & truth,
                                               unsigned int                supersampling) const
{
  this->CheckParameters();
  CheckGrid(worldGrid);
  if (supersampling < 1 || supersampling > 4)
  {
    itkExceptionMacro(<< "supersampling must be 1..4; got " << supersampling);
  }
  const double shell =
    std::max(m_CorticalThicknessMM,
             0.6 * std::max({ worldGrid->GetSpacing()[0], worldGrid->GetSpacing()[1], worldGrid->GetSpacing()[2] }) /
               supersampling);
  const Model     model = BuildModelFor(m_FirstLevel, m_LastLevel, m_CurvatureDegrees, shell, m_Perturbations);
  const Placement pl = WorldPlacement(model, truth, worldGrid);

  MaterialVolumes out;
  out.SoftTissue = AllocateLike<MaterialImageType>(worldGrid);
  out.Bone = AllocateLike<MaterialImageType>(worldGrid);
  float *             soft = out.SoftTissue->GetBufferPointer();
  float *             bone = out.Bone->GetBufferPointer();
  const auto          size = worldGrid->GetLargestPossibleRegion().GetSize();
  const auto          start = worldGrid->GetLargestPossibleRegion().GetIndex();
  const SizeValueType nx = size[0], ny = size[1];
  const unsigned      ss = supersampling;
  const double        inv = 1.0 / (ss * ss * ss);

  auto mt = spinereg::MakeThreader(m_NumberOfWorkUnits);
  mt->ParallelizeArray(
    0,
    size[2],
    [&](SizeValueType k) {
      SizeValueType off = k * nx * ny;
      for (SizeValueType j = 0; j < ny; ++j)
      {
        for (SizeValueType i = 0; i < nx; ++i, ++off)
        {
          const long idx[3] = { static_cast<long>(i) + start[0],
                                static_cast<long>(j) + start[1],
                                static_cast<long>(k) + start[2] };
          double     s = 0.0, b = 0.0;
          for (unsigned a = 0; a < ss; ++a)
          {
            for (unsigned bb = 0; bb < ss; ++bb)
            {
              for (unsigned c = 0; c < ss; ++c)
              {
                const double ci[3] = { idx[0] + (c + 0.5) / ss - 0.5,
                                       idx[1] + (bb + 0.5) / ss - 0.5,
                                       idx[2] + (a + 0.5) / ss - 0.5 };
                double       p[3];
                ApplyAffine(pl.IndexToPhysical, ci, p);
                const Sample sm = EvaluateSample(model, pl, p, idx);
                s += kSoftDensity[static_cast<unsigned>(sm.Class)];
                b += kBoneDensity[static_cast<unsigned>(sm.Class)];
              }
            }
          }
          soft[off] = static_cast<float>(s * inv);
          bone[off] = static_cast<float>(b * inv);
        }
      }
    },
    nullptr);
  return out;
}

SpinePhantomGenerator::TissueImageType::Pointer
SpinePhantomGenerator::GenerateTissueMap(const ImageBase<3> *        worldGrid,
                                         const spinereg::CaseTruth & truth,
                                         LabelImageType::Pointer *   labelsOut) const
{
  this->CheckParameters();
  CheckGrid(worldGrid);
  const double shell =
    std::max(m_CorticalThicknessMM,
             0.6 * std::max({ worldGrid->GetSpacing()[0], worldGrid->GetSpacing()[1], worldGrid->GetSpacing()[2] }));
  const Model             model = BuildModelFor(m_FirstLevel, m_LastLevel, m_CurvatureDegrees, shell, m_Perturbations);
  const Placement         pl = WorldPlacement(model, truth, worldGrid);
  auto                    tissue = AllocateLike<TissueImageType>(worldGrid);
  LabelImageType::Pointer labels;
  if (labelsOut)
  {
    labels = AllocateLike<LabelImageType>(worldGrid);
  }
  unsigned char *     tb = tissue->GetBufferPointer();
  unsigned char *     lb = labels ? labels->GetBufferPointer() : nullptr;
  const auto          size = worldGrid->GetLargestPossibleRegion().GetSize();
  const auto          start = worldGrid->GetLargestPossibleRegion().GetIndex();
  const SizeValueType nx = size[0], ny = size[1];
  auto                mt = spinereg::MakeThreader(m_NumberOfWorkUnits);
  mt->ParallelizeArray(
    0,
    size[2],
    [&](SizeValueType k) {
      SizeValueType off = k * nx * ny;
      for (SizeValueType j = 0; j < ny; ++j)
      {
        for (SizeValueType i = 0; i < nx; ++i, ++off)
        {
          const long   idx[3] = { static_cast<long>(i) + start[0],
                                  static_cast<long>(j) + start[1],
                                  static_cast<long>(k) + start[2] };
          const double ci[3] = { static_cast<double>(idx[0]),
                                 static_cast<double>(idx[1]),
                                 static_cast<double>(idx[2]) };
          double       p[3];
          ApplyAffine(pl.IndexToPhysical, ci, p);
          const Sample s = EvaluateSample(model, pl, p, idx);
          tb[off] = static_cast<unsigned char>(s.Class);
          if (lb)
          {
            lb[off] = s.Label;
          }
        }
      }
    },
    nullptr);
  if (labelsOut)
  {
    *labelsOut = labels;
  }
  return tissue;
}

double
SpinePhantomGenerator::GetNominalHU(Tissue tissue)
{
  return kNominalHU[static_cast<unsigned>(tissue)];
}

const char *
SpinePhantomGenerator::GetTissueName(Tissue tissue)
{
  return kTissueNames[static_cast<unsigned>(tissue)];
}

void
SpinePhantomGenerator::GetMaterialDensities(Tissue tissue, double & softTissue, double & bone)
{
  softTissue = kSoftDensity[static_cast<unsigned>(tissue)];
  bone = kBoneDensity[static_cast<unsigned>(tissue)];
}

void
SpinePhantomGenerator::PrintSelf(std::ostream & os, Indent indent) const
{
  Superclass::PrintSelf(os, indent);
  os << indent << "Preset: " << (m_Preset == SizePreset::Full ? "Full" : "Small") << std::endl;
  os << indent << "Spacing: " << m_Spacing << std::endl;
  os << indent << "Direction: " << m_Direction << std::endl;
  os << indent << "Levels: " << spinereg::VertebraName(m_FirstLevel) << "-" << spinereg::VertebraName(m_LastLevel)
     << std::endl;
  os << indent << "CurvatureDegrees: " << m_CurvatureDegrees << std::endl;
  os << indent << "NoiseSigmaHU: " << m_NoiseSigmaHU << std::endl;
  os << indent << "Seed: " << m_Seed << std::endl;
  os << indent << "CorticalThicknessMM: " << m_CorticalThicknessMM << std::endl;
  os << indent << "NumberOfWorkUnits: " << m_NumberOfWorkUnits << std::endl;
  os << indent << "Perturbed vertebrae: " << m_Perturbations.size() << std::endl;
}

} // namespace itk
