/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkVertebraRigidParameterization.h"

#include "itkSpineRegIO.h"
#include "itkSpineRegRigidPose.h"

#include <algorithm>
#include <cmath>
#include <numeric>

namespace itk
{
void
VertebraRigidParameterization::InitializeFromPose(const std::vector<spinereg::LabelInfo> & infos,
                                                  const RigidTransformType *               pose)
{
  if (infos.empty())
  {
    itkExceptionMacro(<< "per-vertebra parameterisation: no vertebra (empty label list)");
  }
  RigidTransformType::Pointer              identity = RigidTransformType::New();
  const RigidTransformType *               p = pose ? pose : identity.GetPointer();
  const auto                               inverse = spinereg::InvertRigid(p);
  std::vector<int>                         labels;
  std::vector<RigidTransformType::Pointer> transforms;
  for (const auto & info : infos)
  {
    if (info.NumberOfVoxels == 0)
    {
      itkExceptionMacro(<< "per-vertebra parameterisation: label " << info.Label << " is empty");
    }
    labels.push_back(info.Label);
    transforms.push_back(spinereg::ToRigidTransform(p, inverse->TransformPoint(info.Centroid)));
  }
  SetBlocks(labels, transforms);
}

void
VertebraRigidParameterization::SetBlocks(const std::vector<int> &                         labels,
                                         const std::vector<RigidTransformType::Pointer> & transforms)
{
  if (labels.size() != transforms.size())
  {
    itkExceptionMacro(<< "per-vertebra parameterisation: " << labels.size() << " labels but " << transforms.size()
                      << " transforms");
  }
  if (labels.empty())
  {
    itkExceptionMacro(<< "per-vertebra parameterisation: no block");
  }
  std::vector<size_t> order(labels.size());
  std::iota(order.begin(), order.end(), size_t(0));
  std::sort(order.begin(), order.end(), [&labels](size_t a, size_t b) { return labels[a] < labels[b]; });
  m_Labels.clear();
  m_Transforms.clear();
  for (size_t k : order)
  {
    if (!m_Labels.empty() && m_Labels.back() == labels[k])
    {
      itkExceptionMacro(<< "per-vertebra parameterisation: label " << labels[k] << " appears twice");
    }
    if (!transforms[k])
    {
      itkExceptionMacro(<< "per-vertebra parameterisation: null transform for label " << labels[k]);
    }
    auto copy = RigidTransformType::New();
    copy->SetFixedParameters(transforms[k]->GetFixedParameters());
    copy->SetParameters(transforms[k]->GetParameters());
    m_Labels.push_back(labels[k]);
    m_Transforms.push_back(copy);
  }
  this->Modified();
}

int
VertebraRigidParameterization::GetLabel(unsigned int block) const
{
  if (block >= m_Labels.size())
  {
    itkExceptionMacro(<< "block " << block << " out of range (" << m_Labels.size() << " blocks)");
  }
  return m_Labels[block];
}

int
VertebraRigidParameterization::GetBlockOfLabel(int label) const
{
  const auto it = std::find(m_Labels.begin(), m_Labels.end(), label);
  return it == m_Labels.end() ? -1 : static_cast<int>(it - m_Labels.begin());
}

VertebraRigidParameterization::RigidTransformType *
VertebraRigidParameterization::GetTransform(unsigned int block) const
{
  if (block >= m_Transforms.size())
  {
    itkExceptionMacro(<< "block " << block << " out of range (" << m_Transforms.size() << " blocks)");
  }
  return m_Transforms[block];
}

void
VertebraRigidParameterization::UpdateCachedParameters() const
{
  m_Parameters.SetSize(GetNumberOfParameters());
  for (unsigned b = 0; b < m_Transforms.size(); ++b)
  {
    const auto & p = m_Transforms[b]->GetParameters();
    for (unsigned i = 0; i < BlockSize; ++i)
    {
      m_Parameters[BlockSize * b + i] = p[i];
    }
  }
}

const VertebraRigidParameterization::ParametersType &
VertebraRigidParameterization::GetParameters() const
{
  UpdateCachedParameters();
  return m_Parameters;
}

void
VertebraRigidParameterization::SetParameters(const ParametersType & p)
{
  if (p.GetSize() != GetNumberOfParameters())
  {
    itkExceptionMacro(<< "per-vertebra parameterisation: " << p.GetSize() << " parameters given, "
                      << GetNumberOfParameters() << " expected (6 per vertebra)");
  }
  for (unsigned i = 0; i < p.GetSize(); ++i)
  {
    if (!std::isfinite(p[i]))
    {
      itkExceptionMacro(<< "per-vertebra parameterisation: parameter " << i << " is not finite");
    }
  }
  RigidTransformType::ParametersType q(BlockSize);
  for (unsigned b = 0; b < m_Transforms.size(); ++b)
  {
    for (unsigned i = 0; i < BlockSize; ++i)
    {
      q[i] = p[BlockSize * b + i];
    }
    m_Transforms[b]->SetParameters(q);
  }
  this->Modified();
}

VertebraRigidParameterization::ParametersType
VertebraRigidParameterization::GetParametersMovedInFixedSpace(const Vector<double, 3> & displacement) const
{
  ParametersType p = GetParameters();
  for (unsigned b = 0; b < m_Transforms.size(); ++b)
  {
    // T_b(x - d) = R_b (x - d - c) + c + t = T_b(x) - R_b d.
    const auto moved = m_Transforms[b]->GetMatrix() * displacement;
    for (unsigned k = 0; k < 3; ++k)
    {
      p[BlockSize * b + 3 + k] -= moved[k];
    }
  }
  return p;
}

void
VertebraRigidParameterization::UpdateParameters(const OptimizerParameters<double> & update, double factor)
{
  if (update.GetSize() != GetNumberOfParameters())
  {
    itkExceptionMacro(<< "per-vertebra parameterisation: update of size " << update.GetSize() << ", "
                      << GetNumberOfParameters() << " expected");
  }
  ParametersType p = GetParameters();
  for (unsigned i = 0; i < p.GetSize(); ++i)
  {
    p[i] += factor * update[i];
  }
  SetParameters(p);
}

VertebraRigidParameterization::Pointer
VertebraRigidParameterization::DeepCopy() const
{
  Pointer copy = Self::New();
  if (!m_Labels.empty())
  {
    copy->SetBlocks(m_Labels, m_Transforms);
  }
  return copy;
}

std::string
VertebraRigidParameterization::TransformFileName(const std::string & directory, int label)
{
  return directory + "/vertebra_" + std::to_string(label) + ".tfm";
}

void
VertebraRigidParameterization::WriteTransforms(const std::string & directory) const
{
  if (m_Transforms.empty())
  {
    itkExceptionMacro(<< "per-vertebra parameterisation: nothing to write (no block)");
  }
  spinereg::MakeDirectories(directory);
  for (unsigned b = 0; b < m_Transforms.size(); ++b)
  {
    spinereg::WriteTransformAtomic(m_Transforms[b], TransformFileName(directory, m_Labels[b]));
  }
}

VertebraRigidParameterization::Pointer
VertebraRigidParameterization::ReadTransforms(const std::string & directory, const std::vector<int> & labels)
{
  std::vector<RigidTransformType::Pointer> transforms;
  for (int label : labels)
  {
    transforms.push_back(spinereg::ReadRigidTransform(TransformFileName(directory, label)));
  }
  Pointer p = Self::New();
  p->SetBlocks(labels, transforms);
  return p;
}

void
VertebraRigidParameterization::PrintSelf(std::ostream & os, Indent indent) const
{
  Superclass::PrintSelf(os, indent);
  os << indent << "NumberOfBlocks: " << m_Transforms.size() << std::endl;
  for (unsigned b = 0; b < m_Transforms.size(); ++b)
  {
    os << indent << "  label " << m_Labels[b] << ": centre " << m_Transforms[b]->GetCenter() << ", parameters "
       << m_Transforms[b]->GetParameters() << std::endl;
  }
}
} // namespace itk
