/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkSpineRegLabelUtilities.h"

#include <cmath>
#include <sstream>

namespace itk
{
namespace spinereg
{
std::vector<LabelInfo>
ComputeLabelInfo(const LabelImageType * labels)
{
  if (!labels || labels->GetBufferedRegion().GetNumberOfPixels() == 0)
  {
    itkGenericExceptionMacro(<< "the label map is empty");
  }
  const auto   region = labels->GetBufferedRegion();
  const auto   size = region.GetSize();
  const auto   start = region.GetIndex();
  const auto * p = labels->GetBufferPointer();
  struct Acc
  {
    SizeValueType n{ 0 };
    double        s[3]{ 0, 0, 0 };
    Index<3>      lo, hi;
  };
  std::map<int, Acc> acc;
  SizeValueType      k = 0;
  for (SizeValueType z = 0; z < size[2]; ++z)
  {
    for (SizeValueType y = 0; y < size[1]; ++y)
    {
      for (SizeValueType x = 0; x < size[0]; ++x, ++k)
      {
        const int l = p[k];
        if (l == 0)
        {
          continue;
        }
        Acc &                a = acc[l];
        const IndexValueType idx[3] = { static_cast<IndexValueType>(x) + start[0],
                                        static_cast<IndexValueType>(y) + start[1],
                                        static_cast<IndexValueType>(z) + start[2] };
        if (a.n == 0)
        {
          for (unsigned d = 0; d < 3; ++d)
          {
            a.lo[d] = a.hi[d] = idx[d];
          }
        }
        for (unsigned d = 0; d < 3; ++d)
        {
          a.s[d] += idx[d];
          a.lo[d] = std::min(a.lo[d], idx[d]);
          a.hi[d] = std::max(a.hi[d], idx[d]);
        }
        ++a.n;
      }
    }
  }
  std::vector<LabelInfo> out;
  for (const auto & [label, a] : acc)
  {
    LabelInfo info;
    info.Label = label;
    info.NumberOfVoxels = a.n;
    ContinuousIndex<double, 3> c;
    for (unsigned d = 0; d < 3; ++d)
    {
      c[d] = a.s[d] / a.n;
    }
    labels->TransformContinuousIndexToPhysicalPoint(c, info.Centroid);
    info.LowerIndex = a.lo;
    info.UpperIndex = a.hi;
    for (unsigned corner = 0; corner < 8; ++corner)
    {
      ContinuousIndex<double, 3> ci;
      // The box's outer faces: half a voxel beyond the extreme voxel centres.
      ci[0] = (corner & 1) ? a.hi[0] + 0.5 : a.lo[0] - 0.5;
      ci[1] = (corner & 2) ? a.hi[1] + 0.5 : a.lo[1] - 0.5;
      ci[2] = (corner & 4) ? a.hi[2] + 0.5 : a.lo[2] - 0.5;
      Point<double, 3> q;
      labels->TransformContinuousIndexToPhysicalPoint(ci, q);
      info.Corners.push_back(q);
    }
    out.push_back(info);
  }
  return out;
}

LabelInfo
GetLabelInfo(const LabelImageType * labels, int label)
{
  for (const auto & info : ComputeLabelInfo(labels))
  {
    if (info.Label == label)
    {
      return info;
    }
  }
  itkGenericExceptionMacro(<< "label " << label << " (" << VertebraName(label) << ") is not in the label map");
}

void
CheckLabelMapMatches(const ImageBase<3> * image, const LabelImageType * labels)
{
  if (!image || !labels)
  {
    itkGenericExceptionMacro(<< "CheckLabelMapMatches: null image or label map");
  }
  const auto         si = image->GetLargestPossibleRegion().GetSize();
  const auto         sl = labels->GetLargestPossibleRegion().GetSize();
  std::ostringstream why;
  if (si != sl)
  {
    why << "size " << sl << " differs from the CT's " << si;
  }
  else
  {
    for (unsigned d = 0; d < 3; ++d)
    {
      const double sp = image->GetSpacing()[d];
      if (std::abs(sp - labels->GetSpacing()[d]) > 1e-4 * sp)
      {
        why << "spacing " << labels->GetSpacing() << " differs from the CT's " << image->GetSpacing();
        break;
      }
      if (std::abs(image->GetOrigin()[d] - labels->GetOrigin()[d]) > 1e-4 * sp)
      {
        why << "origin " << labels->GetOrigin() << " differs from the CT's " << image->GetOrigin();
        break;
      }
      for (unsigned e = 0; e < 3; ++e)
      {
        if (std::abs(image->GetDirection()(d, e) - labels->GetDirection()(d, e)) > 1e-6)
        {
          why << "direction differs from the CT's";
          d = 3;
          break;
        }
      }
    }
  }
  if (!why.str().empty())
  {
    itkGenericExceptionMacro(<< "the label map does not match the CT: its " << why.str());
  }
}

std::string
VertebraName(int label)
{
  std::ostringstream s;
  if (label >= 1 && label <= 7)
  {
    s << "C" << label;
  }
  else if (label >= 8 && label <= 19)
  {
    s << "T" << (label - 7);
  }
  else if (label >= 20 && label <= 25)
  {
    s << "L" << (label - 19);
  }
  else if (label == 26)
  {
    s << "S";
  }
  else
  {
    s << "label " << label;
  }
  return s.str();
}

int
VertebraLabelFromName(const std::string & name)
{
  if (name.size() < 2)
  {
    return -1;
  }
  int n = 0;
  try
  {
    size_t used = 0;
    n = std::stoi(name.substr(1), &used);
    if (used != name.size() - 1)
    {
      return -1;
    }
  }
  catch (...)
  {
    return -1;
  }
  switch (name[0])
  {
    case 'C':
    case 'c':
      return (n >= 1 && n <= 7) ? n : -1;
    case 'T':
    case 't':
      return (n >= 1 && n <= 12) ? n + 7 : -1;
    case 'L':
    case 'l':
      return (n >= 1 && n <= 6) ? n + 19 : -1;
    default:
      return -1;
  }
}

bool
IsLumbarOneToFive(const std::vector<LabelInfo> & present)
{
  if (present.empty())
  {
    return false;
  }
  for (const auto & info : present)
  {
    if (info.Label < 1 || info.Label > 5)
    {
      return false;
    }
  }
  return true;
}

std::string
VertebraName(int label, const std::vector<LabelInfo> & present)
{
  if (IsLumbarOneToFive(present) && label >= 1 && label <= 5)
  {
    return "L" + std::to_string(label);
  }
  return VertebraName(label);
}

int
VertebraLabelFromName(const std::string & name, const std::vector<LabelInfo> & present)
{
  const int verse = VertebraLabelFromName(name);
  if (IsLumbarOneToFive(present) && verse >= 20 && verse <= 24)
  {
    return verse - 19;
  }
  return verse;
}

LabelImageType::Pointer
RelabelTotalSegmentatorVertebrae(const LabelImageType * labels)
{
  if (!labels || labels->GetBufferedRegion().GetNumberOfPixels() == 0)
  {
    itkGenericExceptionMacro(<< "TotalSegmentator labels: no label map given (or an empty one)");
  }
  auto out = LabelImageType::New();
  out->CopyInformation(labels);
  out->SetRegions(labels->GetBufferedRegion());
  out->Allocate();
  const LabelPixelType * in = labels->GetBufferPointer();
  LabelPixelType *       o = out->GetBufferPointer();
  const size_t           n = labels->GetBufferedRegion().GetNumberOfPixels();
  bool                   anyVertebra = false;
  for (size_t i = 0; i < n; ++i)
  {
    const int code = static_cast<int>(in[i]);
    // 25 sacrum and 26 S1 -> 26 (sacrum); 27 L5 ... 31 L1 -> 24 ... 20;
    // 32 T12 ... 43 T1 -> 19 ... 8; 44 C7 ... 50 C1 -> 7 ... 1.
    const int verse = code == 25 || code == 26 ? 26 : (code >= 27 && code <= 50 ? 51 - code : 0);
    anyVertebra = anyVertebra || verse != 0;
    o[i] = static_cast<LabelPixelType>(verse);
  }
  if (!anyVertebra)
  {
    itkGenericExceptionMacro(<< "TotalSegmentator labels: no vertebra (codes 25-50) in the label map");
  }
  return out;
}

} // namespace spinereg
} // namespace itk
